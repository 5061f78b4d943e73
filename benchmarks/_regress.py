"""The regression check of ``python -m benchmarks.run --check``: a quick scipy_baseline run
against the stored baseline of this backend (``results/baseline/check_<backend>.json``).

Throughput is compared only as the ratio graspjax / SLSQP measured in the same run, and only
between runs on the same kind of device, so the check is meaningful on a loaded or different
CPU; quality (best F) and feasible fractions are compared directly (same seeds, same starts).
"""
from __future__ import annotations

from benchmarks._common import RESULTS
from benchmarks._table import ratio_text

BASELINE_DIR = RESULTS / "baseline"


def compare(baseline: dict, current: dict, *, margin_ratio: float = 0.30, margin_feasible: float = 0.10,
            margin_quality: float = 1e-3) -> tuple[list[str], list[str]]:
    """Regressions of ``current`` against ``baseline`` (two scipy_baseline payloads).

    Returns (regressions, notes). A regression: a feasible fraction lower by more than
    ``margin_feasible`` (absolute) and by more than one restart of the current run (the quick
    subset's 6 restarts move in steps of 1/6, and rounding alone can flip one), a best F higher
    by more than ``margin_quality`` (relative) or lost altogether, a graspjax/SciPy ratio of feasible grasps per second lower by more than
    ``margin_ratio`` (relative). Ratios are compared only when both runs used the same kind of
    device (they are measured within one run, so the host's load cancels, but not the device).
    """
    regressions, notes = [], []
    same_device = (baseline.get("device", {}).get("device_kind") == current.get("device", {}).get("device_kind")
                   and baseline.get("machine", {}).get("jax_backend") == current.get("machine", {}).get("jax_backend"))
    if not same_device:
        notes.append("baseline and current ran on different devices: throughput ratios not compared")

    def quality(where: str, b: dict, c: dict):
        bf, cf = b.get("feasible_fraction"), c.get("feasible_fraction")
        n = c.get("restarts")
        allowed = max(margin_feasible, 1.0 / n + 1e-9) if n else margin_feasible
        if bf is not None and (cf is None or cf < bf - allowed):
            regressions.append(f"{where}: feasible fraction {cf} < baseline {bf} - {allowed:.3g}")
        bF, cF = b.get("best_F_N"), c.get("best_F_N")
        if bF is not None and (cF is None or cF > bF * (1.0 + margin_quality)):
            regressions.append(f"{where}: best F {cF} > baseline {bF} (+{margin_quality:.0e})")

    for name, bp in baseline.get("problems", {}).items():
        cp = current.get("problems", {}).get(name)
        if cp is None:
            regressions.append(f"{name}: missing from the current run")
            continue
        for meth, bs in bp.get("scipy", {}).items():
            if meth in cp.get("scipy", {}):
                quality(f"{name} {meth}", bs, cp["scipy"][meth])
            else:
                notes.append(f"{name} {meth}: not in the current run")
        cur_rows = {(r["dtype"], r["batch"], r.get("lanes")): r for r in cp.get("graspjax", [])}
        for br in bp.get("graspjax", []):
            cr = cur_rows.get((br["dtype"], br["batch"], br.get("lanes")))
            if cr is None:
                notes.append(f"{name} graspjax {br['dtype']} batch {br['batch']}: not in the current run")
                continue
            quality(f"{name} graspjax {br['dtype']} B={br['batch']}", br, cr)
        if same_device:
            for key, bv in bp.get("ratios", {}).items():
                cv = cp.get("ratios", {}).get(key)
                if bv.get("ratio") is None:
                    continue
                if cv is None or cv.get("ratio") is None:
                    regressions.append(f"{name} {key}: ratio lost (baseline {bv['ratio']:.3g})")
                elif cv["ratio"] < bv["ratio"] * (1.0 - margin_ratio):
                    regressions.append(f"{name} {key}: ratio {cv['ratio']:.3g} < baseline {bv['ratio']:.3g} "
                                       f"- {100 * margin_ratio:.0f} %")
    return regressions, notes


def report(baseline: dict, current: dict, base_path, *, margin_ratio: float, margin_feasible: float,
           margin_quality: float) -> int:
    """Print the comparison of ``current`` with ``baseline`` (read from ``base_path``): notes, each
    ratio beside its baseline, and the regressions. Returns the exit status: 1 on a regression."""
    regressions, notes = compare(baseline, current, margin_ratio=margin_ratio,
                                 margin_feasible=margin_feasible, margin_quality=margin_quality)
    for n in notes:
        print("note:", n)
    for name, p in current["problems"].items():
        for key, v in p.get("ratios", {}).items():
            b = baseline["problems"].get(name, {}).get("ratios", {}).get(key, {})
            print(f"{name} {key}: {ratio_text(v.get('ratio'))} (baseline {ratio_text(b.get('ratio'))})")
    if regressions:
        print("REGRESSIONS:")
        for r in regressions:
            print("  " + r)
        return 1
    print(f"check passed against {base_path} (baseline from {baseline['machine']['date']})")
    return 0
