"""Section 7's simulation example (150 s, the fault switching motor -> FDI -> delay every 50 s, Figs. 4-5), its
per-window classification by an expert or a novice, and the check of identified FIR operators against the
model-based transmissibility (5.17)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.cav.config import CAVConfig
from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert
from qbot_lab.runs import Run

__all__ = ["switching_example", "classify_windows", "plot_example", "run_example", "operator_check",
           "plot_operator_check"]


def switching_example(config: CAVConfig, seed: int) -> Run:
    """The 150 s run of Section 7 (segments of ``config.fault.switching_segment`` s)."""
    from qbot_lab.cav.simulate import simulate

    f = config.fault
    cfg = config.replace(sim={"duration": f.switching_segment * len(f.switching_sequence)},
                         fault={"name": "switching"})
    return simulate(cfg, [seed])[0]


def _located_norms(classifier, run: Run) -> tuple[np.ndarray, np.ndarray, int]:
    """Per sample, the class norms at the robot located at that sample, (classes, N); the located robot (N,);
    and where each sample's window starts relative to it (0: k..k+w, the expert; -w: k-w..k, the novice)."""
    if isinstance(classifier, TransmissibilityExpert):
        norms, robots, _ = classifier.located_norms(run)
        return norms, robots, 0
    norms = classifier.class_norms(run, per_sample=True)
    return norms, np.full(run.samples, -1), -classifier.params.window


def classify_windows(classifier, run: Run, window: int) -> dict[str, Any]:
    """Per-sample decisions over a switching run and, per segment, the share of windows lying wholly inside it
    whose lowest residual norm belongs to the segment's class."""
    norms, located, offset = _located_norms(classifier, run)
    classes = list(classifier.classes_)
    finite = ~np.any(np.isnan(norms), axis=0)
    decisions = np.where(finite, np.argmin(np.where(np.isnan(norms), np.inf, norms), axis=0), -1)
    dt = float(run.t[1] - run.t[0])
    segments, hits, total = [], 0, 0
    for seg in run.meta["fault"]["segments"]:
        start, end = int(round(seg["start"] / dt)), int(round(seg["end"] / dt))
        first, last = start - offset, end - window - offset  # windows [k + offset, k + offset + w] inside
        ks = np.arange(max(first, 0), min(last, run.samples))
        ks = ks[finite[ks]]
        correct = int(np.sum(decisions[ks] == classes.index(seg["name"])))
        hits, total = hits + correct, total + len(ks)
        segments.append({"class": seg["name"], "location": seg["location"], "start": seg["start"],
                         "end": seg["end"], "windows": int(len(ks)), "correct": correct,
                         "accuracy": correct / len(ks) if len(ks) else float("nan")})
    return {"classes": classes, "t": run.t.tolist(), "norms": np.where(np.isfinite(norms), norms, np.nan).tolist(),
            "decisions": decisions.tolist(), "located": located.tolist(), "segments": segments,
            "window_accuracy": hits / total if total else float("nan"), "windows": total}


def plot_example(results: dict[str, dict[str, Any]], path: Path) -> None:
    """Fig. 5 analogue: each classifier's residual norms over the switching run, segments marked."""
    from qbot_lab.figures import pyplot, save_png

    plt = pyplot()
    fig, axes = plt.subplots(len(results), 1, figsize=(9, 3.0 * len(results)), sharex=True, squeeze=False)
    for ax, (name, result) in zip(axes[:, 0], results.items()):
        t, norms = np.array(result["t"]), np.array(result["norms"], dtype=float)
        for label, row in zip(result["classes"], norms):
            ax.plot(t, row, lw=1.0, label=f"{label} residual")
        for seg in result["segments"]:
            ax.axvline(seg["start"], color="0.5", lw=0.8, ls="--")
            ax.text(seg["start"] + 1, 0.9, f"{seg['class']} at {seg['location']}: {100 * seg['accuracy']:.0f} %",
                    transform=ax.get_xaxis_transform(), fontsize=8)
        ax.set(ylabel="residual norm (m/s)", yscale="log",
               title=f"{name}: lowest residual is the emulated fault in {100 * result['window_accuracy']:.1f} % "
                     f"of {result['windows']} windows")
        ax.legend(loc="lower right", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    save_png(fig, path)


def run_example(train: Path, model: Path | None, seed: int, out: Path) -> dict[str, dict[str, Any]]:
    """The whole example: the extended expert of a trained ``model`` (the one its novices imitated), or without
    one fitted on the CAV dataset ``train`` (orders by validation); simulate the switching run, classify it window
    by window with the expert and, given the ``model``, its DAgger novice; write ``example.json``,
    ``example_run.npz``, ``example.png`` (Fig. 5) and, with a model, ``fig4_estimates.png`` (a run of each class
    with the novice's online estimates) into ``out``."""
    import json

    from qbot_lab.data.dataset import Dataset
    from qbot_lab.diagnosis.expert.fitting import fit_experts
    from qbot_lab.errors import QbotLabError
    from qbot_lab.runs import save_run, write_bytes

    dataset = Dataset(train)
    if dataset.platform != "cav":
        raise QbotLabError(f"{train} holds {dataset.platform} runs, not CAV runs (qbot-lab cav dataset)")
    if model is not None:
        from qbot_lab.diagnosis.models import check_compatible, load_model

        trained = load_model(model)
        check_compatible(trained, dataset.config, train)
        expert = trained["transmissibility_extended"]
    else:
        runs = list(dataset)
        classes = list(dict.fromkeys(run.label for run in runs))
        expert = fit_experts(runs, classes, rng=np.random.default_rng(seed))["experts"]["transmissibility_extended"]
    run = switching_example(dataset.config, seed)
    results = {"transmissibility_extended (offline)": classify_windows(expert, run, expert.window)}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if model is not None:
        from qbot_lab.cav.simulate import simulate
        from qbot_lab.study.figures import plot_estimates

        novice = trained["dagger"]
        results["dagger (online)"] = classify_windows(novice, run, novice.params.window)
        examples = [simulate(dataset.config.replace(fault={"name": c}), [seed])[0] for c in novice.classes_]
        plot_estimates(novice, examples, out / "fig4_estimates.png", "CAV platoon: online estimates (DAgger)")
    save_run(run, out / "example_run.npz")
    write_bytes(out / "example.json", json.dumps(results).encode())
    plot_example(results, out / "example.png")
    return results


def operator_check(config: CAVConfig, seeds: list[int], d: int = 10, r: int = 50,
                   band: tuple[float, float] = (0.2, 3.0)) -> dict[str, Any]:
    """Identify v2 from (v1, v3) on noise-free FDI runs on link 1 -> 2 and compare the FIR's frequency response
    with the model-based T of (5.17), here (0, 1 / G_3): the identification's known answer. ``band`` in rad/s
    (the reference's and the fault's hold periods of 1-50 s put their energy below about 3 rad/s)."""
    from qbot_lab.cav.platoon import Platoon
    from qbot_lab.cav.simulate import simulate
    from qbot_lab.diagnosis.operators.fir import FIRTransmissibility

    runs = simulate(config.replace(fault={"name": "fdi", "fdi_senders": [1]}), seeds)
    operator = FIRTransmissibility("v2", ("v1", "v3"), d=d, r=r, ridge=1e-9).fit(runs)
    platoon = Platoon(config.platoon.models)
    omega = np.linspace(band[0], band[1], 40)
    model = platoon.transmissibility(2, "d2", omega)
    lags = np.arange(-d, r + 1)
    fir = np.einsum("jm,jw->mw", operator.taps_, np.exp(-1j * np.outer(lags, omega * config.sim.sample_time)))
    relative = np.abs(fir[1] - model[1]) / np.abs(model[1])
    return {"omega": omega.tolist(), "model": {"abs": np.abs(model).tolist(), "phase": np.angle(model).tolist()},
            "fir": {"abs": np.abs(fir).tolist(), "phase": np.angle(fir).tolist()}, "d": d, "r": r,
            "runs": len(runs), "max_relative_error_v3": float(relative.max()),
            "max_abs_v1": float(np.abs(fir[0]).max()), "max_abs_model_v1": float(np.abs(model[0]).max())}


def plot_operator_check(check: dict[str, Any], path: Path) -> None:
    """Bode plot of the model-based T_2 and the identified FIR operator, per pseudo input."""
    from qbot_lab.figures import pyplot, save_png

    plt = pyplot()
    omega = np.array(check["omega"])
    fig, (gain, phase) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for m, name in enumerate(("v1", "v3")):
        gain.plot(omega, np.array(check["model"]["abs"])[m], lw=2, label=f"model T, {name} channel")
        gain.plot(omega, np.array(check["fir"]["abs"])[m], "--", label=f"identified FIR, {name} channel")
        phase.plot(omega, np.degrees(np.array(check["model"]["phase"])[m]), lw=2)
        phase.plot(omega, np.degrees(np.array(check["fir"]["phase"])[m]), "--")
    gain.set(ylabel="|T(j omega)|", title=f"v2 from (v1, v3) under FDI on link 1->2: model (5.17) vs FIR "
                                           f"(d={check['d']}, r={check['r']})")
    gain.legend(fontsize=8)
    phase.set(xlabel="omega (rad/s)", ylabel="phase (deg)")
    fig.tight_layout()
    save_png(fig, path)
