"""The evaluation report: the network against ground truth, beside three baselines."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.coverage import Locator, by_name, coverage, coverage_block
from controller.efsm.evaluation.evaluate import (
    GroundTruth,
    ProgramErrors,
    one_step_mse,
    one_thread,
    program_errors,
    situatedness,
)
from controller.efsm.evaluation.sampling import (
    DEFAULT_MAX_ROWS,
    add_intervals,
    choose_rows,
    interval_block,
)
from controller.efsm.evaluation.world import outcome_counts, world_scores
from controller.efsm.models.cscg import Cscg, CscgConfig
from controller.efsm.models.elman import ElmanNet
from controller.efsm.models.gru import GruNet
from controller.efsm.models.lookup import LookupTable
from controller.efsm.models.train import TrainConfig, make_model, matched_gru_hidden, train
from controller.efsm.truth.graph import EfsmGraph


@dataclass
class Baselines:
    """The three baselines fitted on the training data (no test data enters)."""

    gru: GruNet
    gru_seconds: float
    lookup: LookupTable
    cscg: Cscg
    cscg_seconds: float


def fit_baselines(train_data: EfsmDataset, elman_hidden: int = 8, gru_iterations: int = 2000,
                  lookup_order: int = 2, seed: int = 0, progress: bool = False) -> Baselines:
    """The GRU (`gru_iterations`), the lookup table and the CSCG on `train_data`.

    The GRU has as many weights as an Elman network of `elman_hidden` units, the model it is
    set beside (`matched_gru_hidden`): a 4-unit GRU beside 32 Elman units lost the context
    by horizon 3 (N = 10: 0.69 / 0.24 at h1 / h5), a 16-unit one on the same data scored
    0.95 / 0.76, as the network did (bench/RESULTS.md, issue 15, round 7). It gets fewer
    iterations than the Elman network by default: PyTorch's CPU GRU costs ~8 ms per
    iteration here, and it converges faster."""
    scheme = SymbolScheme.from_meta(train_data.meta)
    gru = make_model("gru", train_data.n_s, matched_gru_hidden(train_data.n_s, elman_hidden),
                     seed)
    assert isinstance(gru, GruNet)
    gru_fit = train(gru, train_data, TrainConfig(iterations=gru_iterations, seed=seed), progress)
    lookup = LookupTable(scheme, lookup_order).fit(train_data)
    cscg_start = time.perf_counter()
    cscg = Cscg(scheme, CscgConfig(seed=seed)).fit(train_data)
    return Baselines(gru, gru_fit.seconds, lookup, cscg, time.perf_counter() - cscg_start)


def evaluation_report(model: ElmanNet | GruNet, train_data: EfsmDataset,
                      test_data: EfsmDataset, truth: GroundTruth, horizon: int = 5,
                      warmup: int = 3, gru_iterations: int = 2000,
                      lookup_order: int = 2, seed: int = 0, progress: bool = False,
                      graph: EfsmGraph | None = None, locate: Locator | None = None,
                      baselines: Baselines | None = None, max_rows: int = DEFAULT_MAX_ROWS,
                      sample_seed: int = 0) -> dict[str, Any]:
    """Closed-loop metrics from every test BP after `warmup` (so each start has a context).

    Every (start, program) row is scored while there are at most `max_rows`; beyond, programs
    (and, if need be, starts) are drawn from `sample_seed` (`evaluation.sampling`), the
    report's "sampled" entry says how many, and every model's horizons carry 95 % intervals
    of their symbol accuracy (bootstrap over starts, and Wilson over rows).

    With the true `graph` (the test BPs carry its state names) the report also has the
    "coverage" block of the model and the "world" block (`evaluation.world`: the outcome
    distributions the runs saw, the model's expected scores under them and the ceiling of a
    predictor that knows the state); `locate` names training BPs as the graph's states
    (default: by their recorded names). `baselines` fitted beforehand (`fit_baselines`, e.g.
    in another process), else fitted here with `gru_iterations`, `lookup_order` and `seed`,
    the GRU as large as `model` (an Elman network's units; else as an 8-unit one).
    """
    scheme = SymbolScheme.from_meta(train_data.meta)
    rows = choose_rows(list(range(warmup, len(test_data))), horizon, max_rows, sample_seed)
    starts, programs = rows.starts, rows.programs
    elman_hidden = model.config.hidden if isinstance(model, ElmanNet) else 8
    fitted = baselines or fit_baselines(train_data, elman_hidden, gru_iterations, lookup_order,
                                        seed, progress)
    gru, lookup, cscg = fitted.gru, fitted.lookup, fitted.cscg

    def scored(m: ElmanNet | GruNet | LookupTable | Cscg) -> tuple[ProgramErrors,
                                                                   dict[str, Any]]:
        err = program_errors(m, test_data, truth, horizon, starts, scheme, programs)
        return err, add_intervals(err.metrics(), err.hits, len(starts), sample_seed)

    def block(m: ElmanNet | GruNet | LookupTable | Cscg) -> dict[str, Any]:
        return {"train_mse": one_step_mse(m, train_data), "horizons": scored(m)[1]}

    errors, horizons = scored(model)
    main = {"train_mse": one_step_mse(model, train_data), "horizons": horizons}
    extra: dict[str, Any] = {}
    if graph is not None:
        located = locate or by_name(graph)
        cov = coverage(graph, train_data, test_data, starts, horizon, scheme, located,
                       programs)
        extra["coverage"] = coverage_block(cov, errors)
        outcomes = outcome_counts(graph, [(train_data, located),
                                          (test_data, lambda p: p.state)])
        with one_thread():
            extra["world"] = world_scores(model, graph, test_data, starts, horizon, scheme,
                                          outcomes, programs).block()
    return {
        "train_mse": main["train_mse"], "horizons": main["horizons"],
        "baselines": {"lookup": block(lookup),
                      "gru": {**block(gru), "seconds": fitted.gru_seconds},
                      "cscg": {**block(cscg), "seconds": fitted.cscg_seconds}},
        "situatedness": situatedness(model, test_data, max_window=min(8, len(test_data) - 2)),
        "test_points": len(test_data), "starts": len(starts), "programs": len(programs),
        "sampled": rows.block(), "interval": interval_block(sample_seed),
        **extra,
    }
