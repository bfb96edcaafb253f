"""Attachment hysteresis: switches need agreement, the client's override wins."""

from __future__ import annotations

import numpy as np
import pytest

from ionet.core.attachment import AttachmentDetector

CLASSES = ("handheld", "pocket", "handbag", "trolley")


def onehot(name: str) -> np.ndarray:
    return np.eye(len(CLASSES))[CLASSES.index(name)]


def test_first_window_decides_at_once() -> None:
    det = AttachmentDetector(CLASSES, switch_windows=3)
    assert det.update(onehot("trolley")) == "trolley"
    assert det.switches == 0


def test_switch_needs_consecutive_agreement() -> None:
    det = AttachmentDetector(CLASSES, switch_windows=3)
    det.update(onehot("handheld"))
    seen = [det.update(onehot(c)) for c in ["pocket", "pocket", "handheld", "pocket", "pocket"]]
    assert seen == ["handheld"] * 5
    assert det.update(onehot("pocket")) == "pocket"
    assert det.switches == 1


def test_override_wins_and_auto_returns_to_detection() -> None:
    det = AttachmentDetector(CLASSES, switch_windows=2)
    det.update(onehot("handheld"))
    det.set_override("handbag")
    assert det.update(onehot("handheld")) == "handbag"
    det.set_override("auto")
    assert det.update(onehot("handheld")) == "handbag"
    assert det.update(onehot("handheld")) == "handheld"


def test_unknown_override_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown attachment"):
        AttachmentDetector(CLASSES).set_override("car")
