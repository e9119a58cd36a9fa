"""Input validity episodes (DESIGN.md §6, INVALID_INPUT).

Every sample a source marks valid is judged by ``check_sample`` against the source's
declared ``bounds`` (always finite, shapes and ranges where declared, rates against the
source's last sample that passed). A rejected sample (marked invalid by its source, or
judged implausible) opens an *episode* for its source: INVALID_INPUT stops the robot from
that tick on and holds it until the source has sent valid samples for ``resume_s``
(engine time) without a rejection; then the episode closes and the mapper re-anchors, so
no tracking jump is integrated into motion. One event per episode, not per sample; every
rejected sample is counted per source.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

from console.plausibility import SampleBounds, check_sample
from console.types import Sample


@dataclass
class Episode:
    """An open INVALID_INPUT episode of one source."""

    reason: str
    """The first rejected sample's reason."""
    start_ns: int
    rejected: int = 1
    good_since_ns: int | None = None
    """Engine time of the first valid sample since the last rejection (None: none yet)."""


class Validity:
    """Per-source episodes and rejected-sample counts.

    Args:
        resume_s: consecutive valid samples needed (engine time, s) to close an episode.
    """

    def __init__(self, resume_s: float) -> None:
        self.resume_ns = int(round(resume_s * 1e9))
        self.rejected: collections.Counter[str] = collections.Counter()
        """Rejected samples per source role (the session's total)."""
        self.open: dict[str, Episode] = {}
        self._last_good: dict[str, Sample] = {}

    def judge(self, role: str, sample: Sample, bounds: SampleBounds | None) -> str:
        """'' when ``sample`` may drive, else why it is rejected (the source's own reason
        for a sample it marked invalid)."""
        if not sample.valid:
            return sample.reason or "invalid sample"
        problem = check_sample(sample, bounds, self._last_good.get(role))
        if not problem:
            self._last_good[role] = sample
        return problem

    def rejected_sample(self, role: str, reason: str, now_ns: int) -> Episode | None:
        """Count a rejected sample; the new episode when this one opens it."""
        self.rejected[role] += 1
        ep = self.open.get(role)
        if ep is not None:
            ep.rejected += 1
            ep.good_since_ns = None
            return None
        ep = self.open[role] = Episode(reason, now_ns)
        return ep

    def valid_sample(self, role: str, now_ns: int) -> None:
        """A sample of ``role`` passed: an open episode starts (or keeps) counting."""
        ep = self.open.get(role)
        if ep is not None and ep.good_since_ns is None:
            ep.good_since_ns = now_ns

    def close_due(self, now_ns: int) -> list[tuple[str, Episode]]:
        """Episodes whose source has been valid for ``resume_s`` by ``now_ns``; closed."""
        done = [(role, ep) for role, ep in self.open.items() if ep.good_since_ns is not None
                and now_ns - ep.good_since_ns >= self.resume_ns]
        for role, _ in done:
            del self.open[role]
        return done

    def problem(self) -> str:
        """The governor's ``input_problem``: '' when no episode is open."""
        for role, ep in self.open.items():
            return f"input {role}: {ep.reason}"
        return ""
