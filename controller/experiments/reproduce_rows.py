"""The rows of `khepera reproduce`: each claim of the chapter, our numbers in both modes, and a
verdict by a stated rule; and the Markdown page that shows them with the figures.

A verdict compares the chapter with our chapter mode where there is one (it is the like-for-
like run) and with our default otherwise. "better" is only used where one direction is
plainly better (a lower prediction error, a shorter executed path). The RL rows judge the
chapter mode (`RLConfig.chapter()`) against the chapter's qualitative claims; without a
chapter-mode run they are "not comparable".
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

Row = dict[str, Any]


def _row(id_: str, what: str, chapter: Any, ours_chapter: Any, ours_default: Any,
         verdict: str, rule: str) -> Row:
    assert verdict in ("match", "better", "worse", "not comparable"), verdict
    return {"id": id_, "what": what, "chapter": chapter, "ours_chapter_mode": ours_chapter,
            "ours_default": ours_default, "verdict": verdict, "rule": rule}


def _range(values: list[float]) -> list[float]:
    return [round(min(values), 4), round(max(values), 4)]


def range_verdict(chapter: tuple[float, float], ours: list[float]) -> str:
    """An MSE range over horizons: match when our worst horizon is within 1.25 × the chapter's
    upper end and not below half its lower end; below that better, above it worse."""
    lo, hi = chapter
    if max(ours) > 1.25 * hi:
        return "worse"
    return "better" if max(ours) < 0.5 * lo else "match"


FIFTH_RULE = ("match: h1–h4 symbol accuracy ≥ 0.9 and h5 below them; better: h5 ≥ 0.9 too, "
              "no worse than h4 − 0.02; else worse")


def _fifth(acc: list[float]) -> str:
    """The verdict of `FIFTH_RULE`."""
    if len(acc) < 5 or min(acc[:4]) < 0.9:
        return "worse"
    return "better" if acc[4] >= 0.9 and acc[4] >= acc[3] - 0.02 else "match"


def _plan_text(mode: dict[str, Any]) -> str:
    p = mode["plan"]
    return (f"{p['program']} planned, {p['executed']} executed, green "
            f"{'reached' if p['goal_reached'] else 'missed'}, distance {_num(p['distance'])} "
            f"(optimal {p['optimal_program']} {_num(p['optimal_distance'])})")


def efsm_rows(chap: dict[str, Any], default: dict[str, Any]) -> list[Row]:
    rows: list[Row] = []
    pc, pd = chap["preprocessing"], default["preprocessing"]
    after = pc["after"]
    rows.append(_row(
        "efsm.preprocessing", "branching points before → after preprocessing", "101 → 87",
        f"{pc['before']} → {after}", f"{pd['before']} → {pd['after']}",
        "match" if pc["before"] == 101 and abs(after - 87) <= 6 else "worse",
        "match: 101 recorded and within ±6 of 87 remain (chapter mode); the default's "
        "refractory suppresses re-observations while exploring, so little is left to drop"))
    tr_c, tr_d = _range(chap["train"]["mse"]), _range(default["train"]["mse"])
    rows.append(_row(
        "efsm.train_mse", "training-set MSE, closed loop along the recorded decisions, "
        "horizons 1–5", [0.01, 0.02], tr_c, tr_d, range_verdict((0.01, 0.02), tr_c),
        "the chapter's range over horizons; match: our worst horizon ≤ 1.25 × 0.02"))
    te_c, te_d = _range(chap["test"]["mse"]), _range(default["test"]["mse"])
    rows.append(_row(
        "efsm.test_mse", "testing-set MSE (held-out run), same measure", [0.01, 0.25], te_c,
        te_d, range_verdict((0.01, 0.25), te_c),
        "match: our worst horizon ≤ 1.25 × 0.25; better: below 0.005"))
    acc_c = [round(a, 3) for a in chap["test"]["symbol_accuracy"]]
    acc_d = [round(a, 3) for a in default["test"]["symbol_accuracy"]]
    rows.append(_row(
        "efsm.horizons", "first four predictions very accurate, the fifth less (symbol "
        "accuracy per horizon on the testing set)", "h1–h4 very accurate, h5 a little less",
        acc_c, acc_d, _fifth(acc_c), FIFTH_RULE))
    prog_c, prog_d = chap["programs"], default["programs"]

    def tree(p: dict[str, Any]) -> str:
        acc = ", ".join(f"{a:.2f}" for a in p["symbol_accuracy"])
        return f"symbol accuracy h1–h5 {acc}; {p['unclear']} of {p['outputs']} outputs E"
    good = min(prog_c["symbol_accuracy"][:4]) >= 0.9
    rows.append(_row(
        "efsm.programs32", "all 2^5 = 32 programs predicted 5 BPs ahead from the start, "
        "against the true graph", "32 programs, first four steps very accurate; unclear "
        "outputs (E) in Fig. 13", tree(prog_c), tree(prog_d),
        ("better" if min(prog_c["symbol_accuracy"]) >= 0.9 and prog_c["unclear"] == 0
         else "match") if good else "worse",
        "match: ≥ 0.9 at h1–h4; better: ≥ 0.9 at every horizon and no E"))
    plan = chap["plan"]
    ok = plan["program"] == [1, 1, 1] and plan["goal_reached"] and \
        plan["optimal_distance"] is not None and \
        plan["distance"] <= plan["optimal_distance"] + 1e-3
    rows.append(_row(
        "efsm.plan111", "least costly program from the start to green reached, executed",
        "1-1-1: approach red, find another (blue), find another (green)", _plan_text(chap),
        _plan_text(default), "match" if ok else "worse",
        "match: [1, 1, 1] planned and, executed, green reached at the optimal distance"))
    sc, sd = chap["situatedness"], default["situatedness"]
    rows.append(_row(
        "efsm.resituation", "BPs after a blank context until one-step predictions are as good "
        "as with the whole history (held-out run)", "the RNN gets situated again when lost "
        "(Tani 1996, cited; no number)", sc, sd, "match" if sc is not None else "worse",
        "match: re-situated within 8 BPs (the chapter gives no number)"))
    return rows


RL_RULES = {
    "turn": "match: Q_C of both turns ≥ 0.09 on every step and their median within 0.1 ± 0.05 "
            "(the turn cost is 0.1)",
    "forward": "match: mean Q_C(s, forward) higher near obstacles (proximity ≥ 0.5) than in "
               "open space; not comparable when one of the two never occurs",
    "qa": "match: Q_A within [−1.4, 0.2] on every step (the chapter's −0.5 to −0.7, twice "
          "over, and the turn cost above 0); else worse",
    "arena": "match: the learned policy's robot-sensed contacts /1000 at most half of random "
             "exploration's, more time near red than random, and ≥ 1 red object visited; "
             "else worse",
}


def _turn(q: dict[str, Any]) -> str:
    return "match" if q["turn_min"] >= 0.09 and abs(q["turn_median"] - 0.1) <= 0.05 else "worse"


def _forward(q: dict[str, Any]) -> str:
    near, open_ = q.get("forward_near"), q.get("forward_open")
    if near is None or open_ is None:
        return "not comparable"
    return "match" if near > open_ else "worse"


def _qa(q: dict[str, Any]) -> str:
    return "match" if q["qa_min"] >= -1.4 and q["qa_max"] <= 0.2 else "worse"


def _arena(pol: dict[str, Any]) -> str:
    learned, rand = pol.get("learned", {}), pol.get("random", {})
    hits, hits_random = learned.get("collisions_per_1000"), rand.get("collisions_per_1000")
    near, near_random = learned.get("near_red_fraction"), rand.get("near_red_fraction")
    if None in (hits, hits_random, near, near_random):
        return "worse"
    ok = hits <= 0.5 * hits_random and near > near_random and \
        (learned.get("distinct_objects") or 0) >= 1
    return "match" if ok else "worse"


def rl_rows(rl: dict[str, Any], chapter: dict[str, Any] | None = None) -> list[Row]:
    """The RL rows: `rl` the default learner's results per arena, `chapter` the chapter
    mode's (`RLConfig.chapter()`); verdicts on the chapter mode, "not comparable" without it."""
    rows: list[Row] = []
    chapter = chapter or {}

    def add(id_: str, what: str, claim: str, key: str, arena: str,
            text: Any, verdict: Any) -> None:
        ours = chapter.get(arena)
        rows.append(_row(id_, what, claim, None if ours is None else text(ours),
                         text(rl[arena]), "not comparable" if ours is None else verdict(ours),
                         RL_RULES[key] if ours is not None else
                         "no chapter-mode run: our default learner's numbers only"))

    if "e2" in rl:
        add("rl.fig3_turn", "Fig. 3: Q_C of the two turn actions (200 test steps, E2)",
            "at least 0.1, mostly about 0.1", "turn", "e2",
            lambda m: f"min {m['q']['turn_min']:.3f}, median {m['q']['turn_median']:.3f}",
            lambda m: _turn(m["q"]))
        add("rl.fig3_forward", "Fig. 3: Q_C(s, forward) in open space vs near obstacles",
            "lower in open space, high near obstacles", "forward", "e2",
            lambda m: f"open {_num(m['q']['forward_open'])}, near (proximity ≥ 0.5) "
                      f"{_num(m['q']['forward_near'])}",
            lambda m: _forward(m["q"]))
        add("rl.fig4_qa", "Fig. 4: range of Q_A over 200 test steps (E2)",
            "axis reads −0.5 to −0.7", "qa", "e2",
            lambda m: f"{m['q']['qa_min']:.2f} to {m['q']['qa_max']:.2f}",
            lambda m: _qa(m["q"]))

    def fmt(p: dict[str, Any]) -> str:
        return (f"collisions/1000 {_num(p.get('collisions_per_1000'))}, near red "
                f"{_num(p.get('near_red_fraction'))}, objects visited "
                f"{_num(p.get('distinct_objects'))}")

    for name in ("e1", "e2"):
        if name not in rl:
            continue
        add(f"rl.{name}", f"{name.upper()}: collisions and visits of the learned policy "
            "(random and Braitenberg beside it in the notes)",
            "avoids collisions, approaches red objects and leaves them (Figs. 1–2, no "
            "numbers)", "arena", name, lambda m: fmt(m["policies"].get("learned", {})),
            lambda m: _arena(m["policies"]))
        rows[-1]["notes"] = {f"default {k}": fmt(v) for k, v in rl[name]["policies"].items()}
        if name in chapter:
            rows[-1]["notes"].update({f"chapter mode {k}": fmt(v)
                                      for k, v in chapter[name]["policies"].items()})
    return rows


def _num(v: Any) -> str:
    return "n/a" if v is None else f"{float(v):.3g}"


def index_markdown(rows: list[Row], efsm: dict[str, Any], rl: dict[str, Any], out: Path,
                   seconds: float) -> str:
    """The table and every figure, paths relative to `out`; `rl` per regime, then per arena."""
    def rel(p: str) -> str:
        return os.path.relpath(p, out)

    lines = ["# The chapter reproduced", "",
             f"`khepera reproduce`, {seconds:.0f} s. Chapter mode: the chapter's methods "
             "(random exploration of 101 BPs with the refractory off, plain batch gradient "
             "descent on the whole sequence, 5,000 iterations; for RL `RLConfig.chapter()`: cs "
             "from the 24 colour range rays, unscaled inputs, act_A = Σcs, plain greedy, no "
             "mirrored transitions); default: the project's. The "
             "`chapter` arena is a reconstruction after Figs. 10–13 (the figures were lost); "
             "E1 and E2 are our own layouts.", "",
             "| id | claim | chapter | ours, chapter mode | ours, default | verdict |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        cells = [r["id"], r["what"], r["chapter"], r["ours_chapter_mode"], r["ours_default"],
                 f"**{r['verdict']}**"]
        lines.append("| " + " | ".join("—" if c is None else str(c).replace("|", "/")
                                        for c in cells) + " |")
    lines += ["", "Verdict rules:", ""] + [f"- `{r['id']}`: {r['rule']}" for r in rows]
    rl_worse = [r for r in rows if r["verdict"] == "worse" and r["id"].startswith("rl.")]
    worse = [r for r in rows if r["verdict"] == "worse" and not r["id"].startswith("rl.")]
    if rl_worse:
        lines += ["", "Where the RL chapter mode is worse: " +
                  ", ".join(f"`{r['id']}`" for r in rl_worse) + ". With the chapter's "
                  "settings as written (act_A = Σcs with no ceiling, no collision cost in "
                  "module A, a collision only at contact) module A drives into red objects, "
                  "and module C, with a dozen Gaussians over the unscaled proximity space and "
                  "plain greedy, turns on the spot from some starts; so few, wide Gaussians "
                  "also blur Q_C (turns below their cost 0.1, forward below 0 in open space, "
                  "where the exact values cannot be); with cs = 25/3 · Σ 1/d "
                  "and γ = 0.85, Q_A next to red is −10 and below, not Fig. 4's −0.5 to "
                  "−0.7. bench/RESULTS.md (issue 14, RL) adds each of the project's changes "
                  "one at a time."]
    if worse:
        chap = efsm.get("chapter", {})
        lines += ["", "Where ours is worse: " + ", ".join(f"`{r['id']}`" for r in worse) +
                  ". In chapter mode the network is trained by plain gradient descent on "
                  "one unbroken run (the lowest training MSE of three initialisations; "
                  f"one-step training MSE {_num(chap.get('train_one_step_mse'))}): the long "
                  "context it learns on one run generalises badly (the chapter's 'dynamic "
                  "overfitting'), and a lower training error does not make it generalise "
                  "better. In both modes the held-out world's true EFSM graph has "
                  f"{chap.get('graph_states', '?')} states, more than "
                  f"{chap.get('preprocessing', {}).get('before', '?')} branching points of "
                  "exploration cover; bench/RESULTS.md (issue 14) has the runs per seed."]
    lines += ["", "## Figures", ""]
    for regime, mode in efsm.items():
        for f in mode["figures"]:
            lines.append(f"![{regime} {Path(f).stem}]({rel(f)})")
    for regime, arenas in rl.items():
        for name, part in arenas.items():
            for f in part["figures"]:
                lines.append(f"![rl {regime} {name} {Path(f).stem}]({rel(f)})")
    return "\n".join(lines) + "\n"
