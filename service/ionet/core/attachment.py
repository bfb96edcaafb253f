"""Which attachment's model a window goes to: classifier votes with hysteresis, override wins."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ionet.core.recording import ATTACHMENTS

AUTO = "auto"


@dataclass
class AttachmentDetector:
    """Switches only after `switch_windows` consecutive windows agree on another class.

    Until the first window is seen there is no current attachment; the first window's most
    likely class is taken at once, so a pose exists for every stride from the start.
    """

    classes: tuple[str, ...] = ATTACHMENTS
    switch_windows: int = 5
    override: str | None = None
    current: str | None = None
    candidate: str | None = None
    votes: int = 0
    switches: int = 0

    def set_override(self, value: str) -> None:
        self.override = self.parse(value)

    def parse(self, value: str) -> str | None:
        """The override `value` names (None for "auto"); ValueError for an unknown one."""
        if value != AUTO and value not in self.classes:
            raise ValueError(f"unknown attachment {value!r}; one of {(AUTO, *self.classes)}")
        return None if value == AUTO else value

    def name(self, moving: bool, proba: np.ndarray | None) -> str:
        """The attachment of the next window: held while still, the vote where the classifier
        scored it (`proba`), else the one before (an override wins in every case)."""
        if not moving:
            return self.resting()
        return self.update(proba) if proba is not None else self.hold()

    def update(self, proba: np.ndarray) -> str:
        """Attachment for the next window given its class probabilities."""
        if self.override is not None:
            return self._switch_to(self.override)
        best = self.classes[int(np.argmax(proba))]
        if self.current is None or best == self.current:
            self.candidate, self.votes = None, 0
            return self._switch_to(best)
        self.votes = self.votes + 1 if best == self.candidate else 1
        self.candidate = best
        if self.votes >= self.switch_windows:
            self.candidate, self.votes = None, 0
            return self._switch_to(best)
        return self.current

    def hold(self) -> str:
        """Attachment for a window the classifier did not score: as the last one's."""
        return self._switch_to(self.resting())

    def resting(self) -> str:
        """Attachment of a window at rest: the one before the stop, unchanged (a phone put
        down is no new class); before any class, the first one, still provisional."""
        return self.override or self.current or self.classes[0]

    def _switch_to(self, value: str) -> str:
        if self.current is not None and value != self.current:
            self.switches += 1
        self.current = value
        return value

    def state_dict(self) -> dict[str, object]:
        return asdict(self)
