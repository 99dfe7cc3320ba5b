"""What the integrity checks cost: the same frames evaluated with the checks off and on.

The checks must reject the wrong poses, not the right ones: of the frames that are correct
without the checks (within 2 % of the height and 2°), the share still reported with them is
the price; the false fixes without and with them are what it buys.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

from feature_localizer.evaluation.criteria import is_correct
from feature_localizer.evaluation.run import AlgorithmReport


@dataclass(frozen=True)
class IntegrityCost:
    """One algorithm's frames without and with the checks."""

    algorithm: str
    frames: int
    correct_without: int
    #: Frames correct without the checks and still localized with them.
    kept: int
    false_fixes_without: int
    false_fixes_with: int
    #: Frames localized without the checks and rejected with them, by check.
    rejected_by: Counter[str] = field(default_factory=Counter)

    @property
    def kept_share(self) -> float:
        """Kept over correct without the checks (1 when there were none)."""
        return self.kept / self.correct_without if self.correct_without else 1.0

    def document(self) -> dict[str, object]:
        """Return the JSON object."""
        return {'algorithm': self.algorithm, 'frames': self.frames,
                'correct_without_checks': self.correct_without, 'correct_kept': self.kept,
                'correct_kept_share': self.kept_share,
                'false_fixes_without_checks': self.false_fixes_without,
                'false_fixes_with_checks': self.false_fixes_with,
                'rejected_by': dict(self.rejected_by)}


def integrity_cost(without: AlgorithmReport, with_checks: AlgorithmReport) -> IntegrityCost:
    """Compare two runs of one algorithm over the same frames.

    Raises
    ------
    ValueError
        If the runs are not of the same algorithm and frames.

    """
    if (without.algorithm != with_checks.algorithm
            or [f.index for f in without.frames] != [f.index for f in with_checks.frames]):
        raise ValueError('the two runs must be of the same algorithm over the same frames')
    correct = kept = 0
    rejected: Counter[str] = Counter()
    for off, on in zip(without.frames, with_checks.frames, strict=True):
        if off.localized and is_correct(off.position_error_rel_height, off.rotation_error_deg):
            correct += 1
            kept += on.localized
        if off.localized and not on.localized:
            rejected[on.check or 'none'] += 1
    return IntegrityCost(without.algorithm, len(without.frames), correct, kept,
                         without.false_fixes, with_checks.false_fixes, rejected)


def integrity_cost_table(costs: Sequence[IntegrityCost]) -> str:
    """Markdown table: correct fixes kept, false fixes without and with the checks."""
    lines = ['| algorithm | frames | correct without checks | kept with checks | kept % | '
             'false fixes without | false fixes with | rejected by |',
             '| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |']
    for c in costs:
        checks = ', '.join(f'{check} {n}' for check, n in c.rejected_by.most_common())
        lines.append(f'| {c.algorithm} | {c.frames} | {c.correct_without} | {c.kept} | '
                     f'{100 * c.kept_share:.1f} | {c.false_fixes_without} | '
                     f'{c.false_fixes_with} | {checks or "—"} |')
    return '\n'.join(lines)
