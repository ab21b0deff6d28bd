"""EOI reports: online when an object's match probability passes a threshold, offline at the end; each explains itself."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from mission.scoring import EOIReport


@dataclass(frozen=True)
class Report:
    """A claim that an EOI is at a place, with the evidence behind it."""

    eoi_id: str
    object_id: int
    x: float
    y: float
    z: float
    t: float
    probability: float
    kind: str  # "online" | "update" | "offline" | "withdrawn" (a standing report taken back)
    evidence: dict[str, Any] = field(default_factory=dict)

    def to_eoi_report(self) -> EOIReport:
        return EOIReport(self.eoi_id, self.x, self.y, self.z, self.t)

    def explain(self) -> str:
        """A few lines a person can read: which object, which frames, which probability terms."""
        e = self.evidence
        lines = [f"{self.kind} report for {self.eoi_id} at t={self.t:.1f} s: object {self.object_id} at "
                 f"({self.x:.1f}, {self.y:.1f}, {self.z:.1f}), P(match) = {self.probability:.3f}"]
        if "withdraws" in e:
            w = e["withdraws"]
            lines.append(f"  withdraws the {w.get('kind', 'online')} report of t={w.get('t', 0.0):.1f} s "
                         f"(then P(match) = {w.get('probability', 0.0):.3f}): the belief fell below the "
                         "withdrawal threshold; the EOI is searched for again")
        if "p_attributes" in e:
            lines.append(f"  P(attributes satisfy '{e.get('formula', '')}') = {e['p_attributes']:.3f} x "
                         f"P(inside an allowed AOI) = {e.get('p_inside', 1.0):.3f}")
        if "colors" in e:
            lines.append("  colour belief: " + ", ".join(f"{k} {v:.2f}" for k, v in
                                                       sorted(e["colors"].items(), key=lambda kv: -kv[1])[:3]))
        if "types" in e:
            lines.append("  type belief: " + ", ".join(f"{k} {v:.2f}" for k, v in sorted(e["types"].items(),
                                                                                        key=lambda kv: -kv[1])))
        if "position_sd_m" in e:
            lines.append(f"  position sd {e['position_sd_m']:.2f} m from {e.get('n_observations', 0)} observation(s)")
        if "frames" in e:
            lines.append(f"  frames: {', '.join(map(str, e['frames'][:20]))}{' ...' if len(e['frames']) > 20 else ''}")
        if "track_ids" in e and e["track_ids"]:
            lines.append(f"  track ids: {', '.join(map(str, e['track_ids']))}")
        if e.get("covariance"):
            lines.append(f"  filter state: covariance {e['covariance']} ({e.get('mode', '')} mode)")
        if e.get("rules"):
            rules = e["rules"]
            text = ", ".join(f"{k} x{v}" for k, v in rules.items()) if isinstance(rules, dict) else str(rules)
            lines.append(f"  world reasoning (observations changed): {text}")
        for o in e.get("observations", [])[-8:]:
            lines.append(f"    frame {o['frame']} t={o['t']:.1f}s: at {o['xyz']} (sd {o['sd_m']} m), {o['color']} "
                         f"{o['type']}, track {o['track_id']}, score {o['score']}")
        return "\n".join(lines)


REPORTS_FORMAT = "neusis-reports/1"


def report_json(r: Report) -> dict[str, Any]:
    """One report as JSON."""
    return {"eoi_id": r.eoi_id, "object_id": r.object_id, "x": r.x, "y": r.y, "z": r.z, "t": r.t,
            "probability": r.probability, "kind": r.kind, "evidence": r.evidence}


def reports_document(online: Sequence[Report], offline: Sequence[Report], extra: dict[str, Any] | None = None,
                     withdrawn: Sequence[Report] = ()) -> dict[str, Any]:
    """The report file (`report.json` of a run): online reports (every one made, withdrawn ones included),
    withdrawals, and offline reports, with their evidence."""
    return {"format": REPORTS_FORMAT, **(extra or {}), "online": [report_json(r) for r in online],
            "withdrawn": [report_json(r) for r in withdrawn], "offline": [report_json(r) for r in offline]}
