"""Platoons of N: Table 2 and the per-position scores at each platoon size, and what the diagnosis costs there.

Per size N and training seed, a reproduction at that size (:func:`qbot_lab.study.reproduce.reproduce` with
``members=N``: every fault class drawn at any follower or link) in ``DIR/N<N>/seed_<S>``. Then, per N:

- Table 2 under both protocols, every method's accuracy (mean and range over the seeds);
- the locating methods' class and localisation accuracy per fault class and member (paper protocol, pooled over
  the seeds), and the worst member's;
- the model's size (the DAgger novice's weights, the extended expert's FIR taps), the online step's median time
  (one lab-tier run fed sample by sample to :class:`~qbot_lab.diagnosis.novice.online.OnlineClassifier` on one
  thread) and per member, and the training's wall time (its log);

a least-squares line of each cost against N with its largest relative residual (how linear it is); and each
smaller size's DAgger novice slid along the largest platoon without retraining
(:func:`~qbot_lab.diagnosis.novice.sliding.slide`), scored on the largest size's lab-tier runs of the same seed
beside the model trained there. The folder::

    DIR/platoons.json   what was asked, per N and seed the results, the summary and the fits
    DIR/platoons.png    accuracy against N, the costs against N with their lines, DAgger's per-position heat map
    DIR/N<N>/seed_<S>/  each reproduction

A reproduction that finished is kept; run again, the same command goes on where it stopped, and a call with more
sizes or seeds adds them to the folder (the online step's time is best measured on an idle machine:
``benchmarks/bench_members.py`` times the folder's novices alone).
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.errors import QbotLabError
from qbot_lab.folders import as_json, claim_folder
from qbot_lab.runs import fault_member, write_bytes

__all__ = ["PlatoonsError", "platoons", "step_time", "linear_fit", "format_platoons", "plot_platoons"]

_FILE = "platoons.json"
#: The methods whose accuracy is followed against N (Table 2 keys).
FOLLOWED = ("transmissibility_extended", "novice_d0", "dagger", "qd", "rf")
#: The locating methods whose per-position scores are pooled.
LOCATING = ("transmissibility_extended", "dagger")


class PlatoonsError(QbotLabError):
    """A platoon-size study that cannot be run as asked."""


def platoons(out: Path, members: Sequence[int], seeds: Sequence[int], scale=None, workers: int = 1,
             lab_rollouts: bool = False, executor: str = "process", scheduler: str | None = None,
             reuse: Path | None = None, say: Callable[[str], None] | None = None,
             progress: Callable[[str, int, int], None] | None = None) -> dict[str, Any]:
    """Run (or finish) the study in ``out`` for platoon sizes ``members`` and training ``seeds`` at ``scale``
    (default: the quick one); returns ``platoons.json``'s content, whose summary covers every reproduction the
    folder holds at those sizes (a later call may add sizes or seeds; finished ones are kept). ``lab_rollouts``,
    ``workers``, ``executor`` and ``scheduler`` go to every reproduction; ``reuse``: another study's folder (or
    one laid out as ``N<N>/seed_<S>``) whose reproductions' datasets, where the same, are linked instead of
    simulated."""
    from dataclasses import asdict

    from qbot_lab.sim.config import MAX_ROBOTS
    from qbot_lab.study.reproduce import reproduce, scale_defaults
    from qbot_lab.study.reproduce import scale as named

    out, say = Path(out), say or (lambda text: None)
    members, seeds = sorted(set(members)), list(seeds)
    if not members or not seeds:
        raise PlatoonsError("the study needs at least one platoon size and one training seed")
    if members[0] < 3 or members[-1] > MAX_ROBOTS:
        raise PlatoonsError(f"--members must lie in 3-{MAX_ROBOTS}, got {members}")
    scale = scale if scale is not None else named("quick")
    asked = as_json({"scale": asdict(scale), "lab_rollouts": lab_rollouts})
    saved = claim_folder(out, _FILE, asked, "platoon-size study", PlatoonsError,
                         differs="another scale or lab-rollout choice", defaults=scale_defaults())
    runs: dict[str, dict[str, Any]] = {} if saved is None else dict(saved["runs"])
    _save(out, asked, runs, members)  # the folder is this study's from now on: an interrupted first size resumes
    start = time.perf_counter()
    for n in members:
        for s in seeds:
            key = f"{n}/{s}"
            if key in runs:
                say(f"[N = {n}, seed {s}] finished earlier: kept")
                continue
            say(f"[N = {n}, seed {s}] reproduction")
            folder = out / f"N{n}" / f"seed_{s}"
            results = reproduce(folder, scale, seed=s, workers=workers, lab_rollouts=lab_rollouts, members=n,
                                executor=executor, scheduler=scheduler, progress=progress,
                                datasets_from=Path(reuse) / f"N{n}" / f"seed_{s}" if reuse else None,
                                say=lambda text, n=n, s=s: say(f"  [N = {n}, seed {s}] {text}"))
            runs[key] = _measure(folder, results)
            say(f"[N = {n}, seed {s}] DAgger {100 * runs[key]['table2']['paper']['dagger']:.1f} % (paper protocol), "
                f"step {runs[key]['step_ms']:.3f} ms, {runs[key]['novice_parameters']} weights")
            _save(out, asked, runs, members)
    largest = members[-1]
    for n in members[:-1]:  # each smaller size's DAgger novice slid along the largest platoon, not retrained
        for s in sorted(int(k.split("/")[1]) for k in runs if k.startswith(f"{n}/")):
            if f"{largest}/{s}" in runs and runs[f"{n}/{s}"].get("slid", {}).get("onto") != largest:
                runs[f"{n}/{s}"]["slid"] = _slid(out / f"N{n}" / f"seed_{s}", out / f"N{largest}" / f"seed_{s}",
                                                 largest)
                say(f"[N = {n}, seed {s}] slid along {largest}: "
                    f"{100 * runs[f'{n}/{s}']['slid']['accuracy']:.1f} % of its lab-tier runs")
                _save(out, asked, runs, members)
    result = _save(out, asked, runs, members)
    result["wall_s"] = time.perf_counter() - start
    plot_platoons(result, out / "platoons.png")
    return result


def _measure(folder: Path, results: dict[str, Any]) -> dict[str, Any]:
    """One reproduction's figures: Table 2's accuracies per protocol, the per-position cells, sizes and times."""
    from qbot_lab.data.dataset import Dataset
    from qbot_lab.diagnosis.models import load_model

    model = load_model(folder / "model")
    log = json.loads((folder / "model" / "log.json").read_text(encoding="utf-8"))
    first = Dataset(folder / "data" / "lab").run(0)
    methods = results["protocols"]["paper"]["methods"]
    return {"table2": {name: {m: v["accuracy"] for m, v in entry["methods"].items()}
                       for name, entry in results["protocols"].items()},
            "positions": {m: methods[m]["positions"]["cells"] for m in LOCATING if "positions" in methods[m]},
            "novice_parameters": model["dagger"].parameter_count, "networks": len(model["dagger"].specs),
            "expert_parameters": model["transmissibility_extended"].parameter_count,
            "step_ms": step_time(model["dagger"], first),
            "train_s": sum(s for e in log["epochs"] for s in e.get("timings_s", {}).values()),
            "robots": first.robots}


def _slid(trained: Path, larger: Path, members: int) -> dict[str, Any]:
    """The DAgger novice of the reproduction in ``trained``, slid along ``members`` robots
    (:func:`~qbot_lab.diagnosis.novice.sliding.slide`), scored on the lab-tier runs of the one in ``larger``."""
    from qbot_lab.data.dataset import Dataset
    from qbot_lab.diagnosis.novice.causal import Novice
    from qbot_lab.diagnosis.novice.sliding import slide
    from qbot_lab.diagnosis.scoring import decide, score, score_positions

    novice = slide(Novice.load(trained / "model", "dagger"), members)
    runs = list(Dataset(larger / "data" / "lab"))
    truth = [run.label for run in runs]
    scores, located = zip(*(novice.verdict(run) for run in runs))
    predicted = [decide(s, novice.classes_) for s in scores]
    result = score(truth, predicted, novice.classes_)
    return {"onto": members, "accuracy": result["accuracy"], "per_class": result["per_class"],
            "positions": score_positions(truth, [fault_member(r.meta["fault"]) for r in runs], predicted, located,
                                         novice.classes_)["cells"]}


def step_time(novice, run, repeats: int = 3) -> float:
    """The online step's median time in ms over every sample of ``run`` (the best of ``repeats`` passes), the
    networks on one thread."""
    from threadpoolctl import threadpool_limits

    from qbot_lab.diagnosis.novice.online import step_times

    with threadpool_limits(1):
        best = min(float(np.median(step_times(novice, run))) for _ in range(repeats))
    return 1e3 * best


def linear_fit(x: Sequence[float], y: Sequence[float]) -> dict[str, float]:
    """The least-squares line y = slope x + intercept and its largest residual relative to y."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    slope, intercept = np.polyfit(x, y, 1) if len(x) > 1 else (0.0, float(y[0]))
    residual = np.abs(y - (slope * x + intercept)) / np.abs(y)
    return {"slope": float(slope), "intercept": float(intercept), "max_relative_residual": float(residual.max())}


def _summary(runs: dict[str, dict[str, Any]], members: Sequence[int]) -> dict[str, Any]:
    """Per N of ``members`` with a finished reproduction: mean and range over its seeds of every followed figure;
    pooled per-position cells; the novices slid along the largest N; the lines fitted against N."""
    sizes = sorted({int(k.split("/")[0]) for k in runs} & set(members))
    per_n: dict[str, Any] = {}
    largest = max(sizes)
    for n in sizes:
        mine = [r for k, r in runs.items() if int(k.split("/")[0]) == n]
        accuracy = {name: {m: _spread([r["table2"][name][m] for r in mine]) for m in mine[0]["table2"][name]}
                    for name in mine[0]["table2"]}
        pooled: dict[str, dict[str, dict[str, dict[str, int]]]] = {}
        for r in mine:
            for method, cells in r["positions"].items():
                for label, members in cells.items():
                    for member, cell in members.items():
                        into = pooled.setdefault(method, {}).setdefault(label, {}).setdefault(
                            member, dict.fromkeys(cell, 0))
                        for field, value in cell.items():
                            into[field] += value
        worst = {method: {field: min(c[field] / c["total"] for members in cells.values() for c in members.values()
                                     if c["total"]) for field in ("class_correct", "located")}
                 for method, cells in pooled.items()}
        per_n[str(n)] = {"seeds": len(mine), "accuracy": accuracy, "positions": pooled, "worst_position": worst,
                         **{k: statistics.median(r[k] for r in mine) for k in ("step_ms", "train_s")},
                         **{k: int(statistics.median(r[k] for r in mine))
                            for k in ("novice_parameters", "expert_parameters", "networks")}}
        per_n[str(n)]["step_ms_per_member"] = per_n[str(n)]["step_ms"] / n
        slid = {k: r["slid"]["accuracy"] for k, r in runs.items() if int(k.split("/")[0]) == n
                and r.get("slid", {}).get("onto") == largest and f"{largest}/{k.split('/')[1]}" in runs}
        if slid:
            gaps = [a - runs[f"{largest}/{k.split('/')[1]}"]["table2"]["paper"]["dagger"] for k, a in slid.items()]
            per_n[str(n)]["slid"] = {"onto": largest, "accuracy": _spread(list(slid.values())),
                                     "minus_native": {"mean": float(np.mean(gaps)), "worst": float(np.min(gaps))}}
    fits = {k: linear_fit(sizes, [per_n[str(n)][k] for n in sizes])
            for k in ("novice_parameters", "expert_parameters", "step_ms", "train_s")}
    return {"members": per_n, "fits": fits}


def _cell(spread: dict[str, float]) -> str:
    return f"{100 * spread['mean']:.1f} % [{100 * spread['min']:.1f}-{100 * spread['max']:.1f}]"


def _spread(values: Sequence[float]) -> dict[str, float]:
    return {"mean": float(np.mean(values)), "min": float(np.min(values)), "max": float(np.max(values))}


def _save(out: Path, asked: dict[str, Any], runs: dict[str, Any], members: Sequence[int]) -> dict[str, Any]:
    done = [k for k in runs if int(k.split("/")[0]) in members]
    result = {"kind": "qbot_lab.platoons", "asked": asked, "members": list(members), "runs": runs,
              "summary": _summary(runs, members) if done else None}
    write_bytes(out / _FILE, json.dumps(result, indent=1).encode())
    return result


def format_platoons(result: dict[str, Any], markdown: bool = False) -> str:
    """Per N: DAgger's and the expert's Table 2 (paper protocol, mean [range]), their worst position's class and
    localisation accuracy, the model's size and the online step; then the lines fitted against N."""
    from qbot_lab.diagnosis.scoring import format_table

    summary = result["summary"]
    rows = []
    for n, entry in summary["members"].items():
        acc, worst = entry["accuracy"]["paper"], entry["worst_position"]
        rows.append([n, str(entry["seeds"]), *(_cell(acc[m]) for m in ("transmissibility_extended", "dagger", "qd")),
                     *(f"{100 * worst[m]['class_correct']:.0f} / {100 * worst[m]['located']:.0f} %"
                       for m in LOCATING if m in worst),
                     f"{entry['novice_parameters']:,}", f"{entry['step_ms']:.3f} ({entry['step_ms_per_member']:.3f})",
                     f"{entry['train_s']:.0f}"])
    head = ["N", "seeds", "expert (lab tier)", "DAgger (lab tier)", "QD (lab tier)",
            "expert: worst member, class / located", "DAgger: worst member, class / located", "novice weights",
            "online step, ms (per member)", "training, s"]
    slid = [f"N = {n} slid along {e['slid']['onto']}: {_cell(e['slid']['accuracy'])}, "
            f"{100 * e['slid']['minus_native']['mean']:+.1f} points against the native model (worst seed "
            f"{100 * e['slid']['minus_native']['worst']:+.1f})" for n, e in summary["members"].items() if "slid" in e]
    fits = "; ".join(f"{k}: {f['slope']:.4g} per member, largest residual {100 * f['max_relative_residual']:.1f} %"
                     for k, f in summary["fits"].items())
    text = format_table(head, rows, markdown=markdown) + f"\n\nlines against N: {fits}"
    return text + "".join(f"\n\n{line}" for line in slid)


def plot_platoons(result: dict[str, Any], path: Path) -> None:
    """Accuracy against N (mean, seeds' range), the costs against N with their fitted lines, and DAgger's
    per-position class accuracy at the largest N."""
    from qbot_lab.figures import pyplot, save_png
    from qbot_lab.study.table2 import NAMES

    plt = pyplot()
    summary = result["summary"]
    sizes = [int(n) for n in summary["members"]]
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    for m in FOLLOWED:
        spread = [summary["members"][str(n)]["accuracy"]["paper"].get(m) for n in sizes]
        if None in spread:
            continue
        mean = [100 * s["mean"] for s in spread]
        axes[0].plot(sizes, mean, "o-", label=NAMES[m].split(" (")[0])
        axes[0].fill_between(sizes, [100 * s["min"] for s in spread], [100 * s["max"] for s in spread], alpha=0.15)
    axes[0].set(xlabel="robots in the platoon (N)", ylabel="% of lab-tier runs", title="Table 2 against N")
    axes[0].legend(fontsize=7)
    for key, label, ax, colour in (("step_ms", "online step (ms)", axes[1], "C0"),
                                   ("train_s", "training (s, right)", axes[1].twinx(), "C1")):
        values = [summary["members"][str(n)][key] for n in sizes]
        fit = summary["fits"][key]
        ax.plot(sizes, values, "o", color=colour, label=label)
        ax.plot(sizes, [fit["slope"] * n + fit["intercept"] for n in sizes], "--", color=colour)
        ax.set_ylabel(label, color=colour)
    axes[1].set(xlabel="robots in the platoon (N)", title="cost against N (dashed: fitted lines)")
    largest = summary["members"][str(sizes[-1])]["positions"].get("dagger", {})
    labels = list(largest)
    followers = sorted({int(m) for c in largest.values() for m in c})
    grid = np.full((len(labels), len(followers)), np.nan)
    for i, label in enumerate(labels):
        for j, member in enumerate(followers):
            c = largest[label].get(str(member))
            if c and c["total"]:
                grid[i, j] = 100 * c["class_correct"] / c["total"]
    axes[2].imshow(grid, cmap="RdYlGn", vmin=50, vmax=100, aspect="auto")
    for (i, j), value in np.ndenumerate(grid):
        if np.isfinite(value):
            axes[2].text(j, i, f"{value:.0f}", ha="center", va="center", fontsize=7)
    axes[2].set_xticks(range(len(followers)), followers)
    axes[2].set_yticks(range(len(labels)), labels)
    axes[2].set(xlabel="member", title=f"DAgger, class % per member (N = {sizes[-1]}, lab tier)")
    fig.tight_layout()
    save_png(fig, path)
