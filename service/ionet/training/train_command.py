"""`ionet train`: fit one odometry model (or the attachment classifier) into a run folder."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from ionet.cli_errors import CommandError
from ionet.core.features import FRAMES, HEADINGS
from ionet.core.readers import DEFAULT_DATA
from ionet.core.recording import ATTACHMENTS
from ionet.training.config import NETWORKS, TrainConfig
from ionet.training.data import JOINT, LABEL_KINDS, SOURCES

D = TrainConfig()  # the options' defaults are the config's: one source
# The options that are TrainConfig fields of the same name.
CONFIG_OPTIONS = (
    "attachment",
    "frame",
    "heading",
    "labels",
    "augment",
    "offset",
    "network",
    "hidden",
    "embed",
    "chunk",
    "epochs",
    "patience",
    "max_minutes",
    "batch",
    "train_stride",
    "lr",
    "kappa",
    "dropout",
    "weight_decay",
    "seed",
    "threads",
)


def add_shape_options(p: argparse.ArgumentParser) -> None:
    """The network's size: LSTM units, and for `stride` its embedding and chunk."""
    p.add_argument("--hidden", type=int, default=D.hidden, help="LSTM units")
    p.add_argument("--embed", type=int, default=D.embed, help="stride network: embedding")
    p.add_argument(
        "--chunk",
        type=int,
        default=D.chunk,
        help="stride network: samples per embedding, a divisor of 200",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train an IONet model or the attachment classifier",
        description="Train on the train split; early stopping on the val split only.",
    )
    p.add_argument("--data", type=Path, default=DEFAULT_DATA, help="datasets root")
    p.add_argument("--out", type=Path, required=True, help="run folder (checkpoint, summary)")
    p.add_argument(
        "--classifier",
        action="store_true",
        help="train the attachment classifier instead of an odometry model",
    )
    p.add_argument(
        "--attachment",
        choices=[*ATTACHMENTS, JOINT],
        default=D.attachment,
        help="whose recordings to train on; joint: all of them",
    )
    p.add_argument(
        "--sources",
        default=",".join(D.sources),
        help=f"comma-separated datasets to use, of {','.join(SOURCES)}",
    )
    p.add_argument("--frame", choices=FRAMES, default=D.frame, help="input frame")
    p.add_argument(
        "--heading",
        choices=HEADINGS,
        default=D.heading,
        help="heading formulation of the labels",
    )
    p.add_argument(
        "--labels",
        choices=LABEL_KINDS,
        default=D.labels,
        help="ground-truth labels",
    )
    p.add_argument(
        "--augment",
        default=D.augment,
        help="comma-separated of rotation,bias,scale,jitter; 'all' or 'none'",
    )
    p.add_argument(
        "--offset",
        type=int,
        default=D.offset,
        help="label stride ends this many samples before the window end (0: last)",
    )
    p.add_argument(
        "--network",
        choices=NETWORKS,
        default=D.network,
        help="ionet: the paper's Bi-LSTM over 200 samples; stride: over 20 stride embeddings",
    )
    add_shape_options(p)
    p.add_argument("--epochs", type=int, default=D.epochs, help="most epochs")
    p.add_argument(
        "--patience",
        type=int,
        default=D.patience,
        help="stop after this many epochs without a better val loss",
    )
    p.add_argument("--max-minutes", type=float, default=D.max_minutes, help="stop after this long")
    p.add_argument("--batch", type=int, default=D.batch, help="windows per step")
    p.add_argument(
        "--train-stride",
        type=int,
        default=D.train_stride,
        help="samples between training windows per epoch (random phase)",
    )
    p.add_argument("--lr", type=float, default=D.lr, help="Adam learning rate")
    p.add_argument(
        "--kappa",
        type=float,
        default=D.kappa,
        help="weight of the heading term in the loss",
    )
    p.add_argument("--dropout", type=float, default=D.dropout, help="LSTM dropout")
    p.add_argument(
        "--weight-decay",
        type=float,
        default=D.weight_decay,
        help="AdamW's decoupled weight decay",
    )
    p.add_argument("--seed", type=int, default=D.seed, help="random seed")
    p.add_argument("--threads", type=int, default=D.threads, help="torch CPU threads")
    p.add_argument("--no-progress", action="store_true", help="no tqdm bar (logs only)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    sources = tuple(s for s in args.sources.split(",") if s)
    unknown = set(sources) - set(SOURCES)
    if unknown:
        raise CommandError(f"--sources: unknown {sorted(unknown)}; choose from {','.join(SOURCES)}")
    if args.classifier:
        from ionet.training.classifier import ClassifierConfig, fit_classifier

        fit_classifier(
            ClassifierConfig(sources=sources, seed=args.seed, threads=args.threads),
            args.data,
            args.out,
        )
        return 0
    from ionet.training.train import fit

    cfg = TrainConfig(sources=sources, **{k: getattr(args, k) for k in CONFIG_OPTIONS})
    summary = fit(cfg, args.data, args.out, progress=not args.no_progress)
    val = summary["val"]
    logging.info(
        "best epoch %d: val ATE %.2f m, RPE10 %.2f m; %.0f s",
        summary["best_epoch"],
        val["ate"],
        val["rpe10"],
        summary["train_seconds"],
    )
    return 0
