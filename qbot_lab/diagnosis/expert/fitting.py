"""Offline evaluation of the transmissibility experts: orders chosen by validation, ablation, held-out scores."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from qbot_lab.diagnosis.expert.classifier import LAG_WEIGHTS, extended_expert, fault_targets, paper_expert
from qbot_lab.diagnosis.scoring import score
from qbot_lab.diagnosis.expert.selection import ranked, search_sample, select, validation_split
from qbot_lab.diagnosis.training.config import TrainingConfig
from qbot_lab.diagnosis.operators.fir import check_runs
from qbot_lab.data.platforms import platform_of_run
from qbot_lab.errors import QbotLabError, UnstableFitError
from qbot_lab.runs import Run

__all__ = ["fit_experts", "evaluate_experts", "reversed_detectors"]


def _check_sets(train: Sequence[Run], test: Sequence[Run]) -> list[str]:
    check_runs(list(train) + list(test))
    classes = list(dict.fromkeys(run.label for run in train))
    unknown = sorted({run.label for run in test} - set(classes))
    if unknown:
        raise QbotLabError(f"the test set has class(es) {', '.join(unknown)} that the training set lacks")
    shared = {run.meta.get("seed") for run in train} & {run.meta.get("seed") for run in test}
    if shared:
        raise QbotLabError(f"the test set shares {len(shared)} run seed(s) with the training set; "
                           "generate it with another --seed")
    return classes


def reversed_detectors(fit: Sequence[Run], held: Sequence[Run], targets: Sequence[int], d: int = 10,
                       r: int = 50) -> list[int]:
    """Robots whose healthy relation is identified better backwards (the predecessor's speed from theirs): per
    robot, both directions are fitted on the ``fit`` runs where it is healthy and compared by their median
    relative residual on the ``held`` healthy runs. A FIR of the forward relation needs the robot's slow modes;
    the backward one needs its zeros' (the CAV platoon's model-2 cars: a 17 s mode, zeros at 4 s; model 3: a
    4.4 s pair)."""
    from qbot_lab.diagnosis.expert.classifier import fault_target
    from qbot_lab.diagnosis.operators.fir import FIRTransmissibility, signal

    chosen = []
    for target in targets:
        fit_ok = [run for run in fit if fault_target(run) != target]
        held_ok = [run for run in held if fault_target(run) != target]
        errors = []
        for output, source in ((f"v{target}", f"v{target - 1}"), (f"v{target - 1}", f"v{target}")):
            op = FIRTransmissibility(output, (source,), d=d, r=r, ridge=1e-6).fit(fit_ok)
            rel = []
            for run in held_ok:
                estimate, valid = op.predict(run)
                y = signal(run, output)[valid]
                rel.append(np.sqrt(np.mean((y - estimate[valid]) ** 2) / max(np.mean(y**2), 1e-12)))
            errors.append(float(np.median(rel)))
        if errors[1] < errors[0]:
            chosen.append(target)
    return chosen


def fit_experts(train: Sequence[Run], classes: Sequence[str], window: int = 100,
                rng: np.random.Generator | None = None, validation: float = 0.25,
                yaw_signal: str = "w", search_per_class: int = TrainingConfig.search_per_class) -> dict[str, Any]:
    """Choose orders (and, for the extended expert, show each addition's gain) on a validation split of at most
    ``search_per_class`` training runs per class (:func:`~qbot_lab.diagnosis.expert.selection.search_sample`), then fit
    the chosen experts on all training runs. ``yaw_signal``: the yaw channel of the extended expert's operators,
    ``"w"`` (the encoders) or ``"g"`` (the gyro)."""
    rng = rng if rng is not None else np.random.default_rng(0)
    searched = search_sample(train, search_per_class)
    fit, held = validation_split(searched, validation, rng)
    platform = platform_of_run(train[0])  # its yaw channel, its delaying classes, its FIR order grid
    yaw, turn = platform.yaw, yaw_signal
    where = {"robots": train[0].robots, "targets": fault_targets(train), "holding": platform.holding(),
             "dropping": platform.dropping()}
    if not yaw:
        where["reverse_detectors"] = reversed_detectors(fit, held, sorted({t for ts in where["targets"].values()
                                                                           for t in ts}))
    plain = {**where, "dropping": ()}  # the rows before the held-speed operator's
    ablation = {
        "paper operator": lambda: paper_expert(classes, window=window),
        "bank (class x robot), speed only": lambda: extended_expert(classes, window=window, locate=False,
                                                                     yaw=False, lag=False, **plain),
        "+ fault localisation": lambda: extended_expert(classes, window=window, yaw=False, lag=False, **plain),
    }
    if yaw:
        ablation["+ yaw-rate operators"] = lambda: extended_expert(classes, window=window, lag=False,
                                                                   yaw_signal=turn, **plain)
    ablation["+ lag-aware delay operator"] = lambda: extended_expert(classes, window=window, yaw=yaw,
                                                                     yaw_signal=turn, **plain)
    if set(classes) & set(where["dropping"]):
        ablation["+ held-speed operator (lost messages)"] = lambda: extended_expert(classes, window=window, yaw=yaw,
                                                                                    yaw_signal=turn, **where)
    _, ablation_rows = select(ablation, fit, held, classes)
    chosen, experts, order_rows, fit_s = {}, {}, {}, {}
    makers = (("transmissibility", paper_expert),
              ("transmissibility_extended", lambda c, **kw: extended_expert(c, yaw=yaw, yaw_signal=turn, **where,
                                                                            **kw)))
    for key, make in makers:
        grid = {f"d={d} r={r}": (lambda d=d, r=r, make=make: make(classes, d=d, r=r, window=window))
                for d, r in platform.order_grid}
        best, order_rows[key] = select(grid, fit, held, classes)
        d, r = (int(part.split("=")[1]) for part in best.split())
        chosen[key] = {"d": d, "r": r}
        if key == "transmissibility_extended" and platform.rational_orders:
            extra, rows, experts[key], fit_s[key] = _fit_rational(make, classes, d, r, window,
                                                                  platform.healthy_relation,
                                                                  platform.rational_orders, fit, held, train)
            chosen[key].update(extra)
            order_rows[key] += rows
        else:
            start = time.perf_counter()
            experts[key] = make(classes, d=d, r=r, window=window).fit(train)
            fit_s[key] = time.perf_counter() - start
    return {"experts": experts, "orders": chosen, "order_search": order_rows, "ablation": ablation_rows,
            "validation_runs": len(held), "fit_s": fit_s}


def _fit_rational(make, classes: Sequence[str], d: int, r: int, window: int, healthy: Sequence[str],
                  orders: Sequence[int], fit: Sequence[Run], held: Sequence[Run],
                  train: Sequence[Run]) -> tuple[dict, list[dict], Any, float]:
    """The rational hypotheses' order (highest validation accuracy, then mean margin), then the lag-aware
    hypothesis' weight (highest accuracy, then worst margin: the weight moves the boundary between the delay
    and the other classes), with the detectors' FIR orders ``d``, ``r`` fixed; then the expert fitted on all
    ``train`` runs. An order stable on the validation split can come out unstable on all runs: the next order
    in the validation ranking is taken, and ``rational_refused`` lists those passed over. Returns the settings,
    the rows, the expert and its fit's seconds."""
    def candidate(**kw):
        return lambda: make(classes, d=d, r=r, window=window, healthy_relation=healthy, **kw)

    _, rows = select({f"rational n={n}": candidate(rational=n) for n in orders}, fit, held, classes)
    refused: list[int] = []
    for name in ranked(rows):
        n = int(name.split("=")[1])
        best, weighed = select({f"rational n={n} lag weight {w:g}": candidate(rational=n, lag_weight=w)
                                for w in LAG_WEIGHTS}, fit, held, classes, tie="worst")
        rows += weighed
        settings = {"rational": n, "healthy_relation": list(healthy), "lag_weight": float(best.split()[-1])}
        start = time.perf_counter()
        try:
            expert = make(classes, d=d, r=r, window=window, **settings).fit(train)
        except UnstableFitError as error:
            refused.append(n)
            rows.append({"candidate": f"rational n={n} on all training runs", "error": str(error)})
            continue
        if refused:
            settings["rational_refused"] = refused
        return settings, rows, expert, time.perf_counter() - start
    raise UnstableFitError(f"every rational order ({', '.join(map(str, orders))}) identified an unstable operator "
                           "on all training runs")


def evaluate_experts(train: Sequence[Run], test: Sequence[Run], window: int = 100,
                     rng: np.random.Generator | None = None) -> dict[str, Any]:
    """Fit both experts on ``train`` and score them on ``test``: per-class k/n, accuracy, confusion, timings."""
    classes = _check_sets(train, test)
    start = time.perf_counter()
    fitted = fit_experts(train, classes, window, rng)
    selection_s = time.perf_counter() - start
    results: dict[str, Any] = {"classes": classes, "window": window, "orders": fitted["orders"],
                               "ablation_on_validation": fitted["ablation"], "order_search": fitted["order_search"],
                               "timings": {"selection_and_fit_s": selection_s}}
    truth = [run.label for run in test]
    for key, expert in fitted["experts"].items():
        results["timings"][f"{key}_fit_s"] = fitted["fit_s"][key]
        start = time.perf_counter()
        predicted = expert.predict(test)
        results["timings"][f"{key}_classify_s"] = time.perf_counter() - start
        results[key] = score(truth, predicted, classes)
    return results
