"""The ``evaluate`` command: every fusion mode with both stereo sources and the classical baselines, on
the synthetic test split, the Motorcycle tele-wide sample and any KITTI/SceneFlow/Middlebury folder,
reported as the paper reports them (D1 and EPE over all pixels, the centre and the surround)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

from app.evaluation.baselines import BASELINES
from app.evaluation.metrics import MetricAccumulator
from app.inference.modes import FUSION_MODES, StereoSource
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry


# The paper's error rates (D1-all, cen, sur %) on the KITTI 2015 validation set (Tables I, III and VI) for the
# mode that is its row; printed beside ours on KITTI data. Its KITTI models are trained on KITTI 2015.
PAPER_KITTI = {
    "sm": ("MT-TW-SMNet", 12.70, 1.94, 18.99),
    "side": ("SHG-SIDENet", 12.62, 7.31, 15.80),
    "rgbd": ("RGBD-SHG-SIDENet(MT)", 10.37, 3.07, 14.73),
    "rgbd_ds": ("RGBD-SHG-SIDENet(MT) + DS", 10.15, 1.94, 14.73),
    "shg": ("+ MT-TW-SMNet + SHG", 9.84, 2.50, 14.24),
    "full": ("MT-TW Fusion (+ SHG + DS)", 9.64, 1.94, 14.24),
}


def dataset_label(spec: str, sample, split: str) -> str:
    """The table a sample is reported in: its spec, or for the real stereo folder its split and kind
    (KITTI streets and Middlebury rooms are reported apart)."""
    kind = sample.meta.get("kind") if sample.meta.get("dataset") == "realstereo" else None
    return f"realstereo-{split}/{kind}" if kind else spec


def iter_dataset(spec: str, n: int, hw: tuple[int, int] | None, split: str = "val") -> Iterator:
    """Tele-wide samples of a dataset spec: synth-test, synth-val, motorcycle, or kind:DIR.

    synth-val is the validation seeds at full size: for choosing between models and settings, so the test
    split and Motorcycle stay measurements only. ``realstereo:DIR`` reads the real stereo folder's fixed
    ``split`` (train, val or all; configs/splits/realstereo.json), its real scenes only."""
    from app.training import datasets

    if spec in ("synth-test", "synth-val"):
        from app.synth import FAMILIES, make_sample, split_seeds

        for seed in split_seeds(spec.removeprefix("synth-"), n):
            yield make_sample(seed, FAMILIES[seed % len(FAMILIES)], hw=hw)
    elif spec == "motorcycle":
        yield datasets.motorcycle_sample()
    elif ":" in spec:
        kind, folder = spec.split(":", 1)
        if kind == "realstereo":
            from app.training.realstereo import REAL_KINDS, iter_realstereo

            yield from iter_realstereo(Path(folder), split, REAL_KINDS)
            return
        readers = {"kitti": datasets.iter_kitti2015, "sceneflow": datasets.iter_sceneflow,
                   "middlebury": datasets.iter_middlebury}
        if kind not in readers:
            raise SystemExit(f"error: unknown dataset kind {kind!r}; use one of realstereo, {', '.join(readers)}")
        yield from readers[kind](Path(folder))
    else:
        raise SystemExit(f"error: unknown dataset {spec!r}")


def methods(pipeline: Pipeline, modes: list[str], stereos: list[StereoSource]) -> dict:
    """label -> fn(sample) -> disparity, for the baselines and every available mode/stereo pair."""
    out = {name: (lambda s, f=fn: f(s.wide, s.tele, s.rig)) for name, fn in BASELINES.items()}
    for mode in modes:
        for stereo in stereos:
            if pipeline.availability(mode, stereo)[0]:
                out[f"{mode}/{stereo.value}"] = (lambda s, m=mode, st=stereo: pipeline.run(
                    PipelineRequest(s.wide, s.tele, s.rig, m, st)).disparity)
    return out


def evaluate(datasets: list[str], modes: list[str], stereos: list[StereoSource], store: Path, n: int,
             hw: tuple[int, int] | None, split: str = "val", per_scene: bool = False, backend: str = "torch",
             onnx_cache: Path | None = None) -> list[dict]:
    """Rows of D1/EPE per dataset (real data: per split and kind) and method; with ``per_scene`` also one
    row per real scene, labelled ``dataset:scene``, for targets that must hold on every scene. ``backend``
    runs the networks in torch or onnxruntime (app.inference.engines)."""
    pipeline = Pipeline(ModelRegistry.load(store, backend=backend, onnx_cache=onnx_cache))
    fns = methods(pipeline, modes, stereos)
    accs: dict[str, dict[str, MetricAccumulator]] = {}   # dataset label -> method -> metrics
    times: dict[str, dict[str, float]] = {}
    for spec in datasets:
        for sample in iter_dataset(spec, n, hw, split):
            label_ds = dataset_label(spec, sample, split)
            real = label_ds != spec  # a scene of the real stereo folder
            groups = [label_ds] + ([f"{label_ds}:{sample.name}"] if per_scene and real else [])
            for g in groups:
                accs.setdefault(g, {k: MetricAccumulator() for k in fns})
                times.setdefault(g, dict.fromkeys(fns, 0.0))
            for label, fn in fns.items():
                t0 = time.perf_counter()
                pred = fn(sample)
                spent = time.perf_counter() - t0
                for g in groups:
                    times[g][label] += spent
                    # every labelled pixel counts, occluded ones too, as in KITTI's disp_occ ground truth
                    accs[g][label].add(pred, sample.disparity, sample.rig)
    table = []
    for label_ds, by_method in accs.items():
        for label, acc in by_method.items():
            r = acc.result()
            table.append({"dataset": label_ds, "method": label, **{k: round(v, 3) for k, v in r.items()},
                          "ms_per_pair": round(1000 * times[label_ds][label] / max(1, r["samples"]), 1)})
    return table


def _paper_cell(row: dict) -> str:
    paper = PAPER_KITTI.get(row["method"].split("/")[0]) if "kitti" in row["dataset"] else None
    return f"{paper[1]:.2f} / {paper[2]:.2f} / {paper[3]:.2f} ({paper[0]})" if paper else ""


def format_table(rows: list[dict]) -> str:
    """One markdown table; on KITTI data a last column gives the paper's KITTI 2015 row for the same mode."""
    paper = any("kitti" in r["dataset"] for r in rows)
    head = "| dataset | method | D1-all % | D1-cen % | D1-sur % | EPE-all px | EPE-cen | EPE-sur | ms/pair |"
    head += " paper, KITTI 2015 val: D1-all / cen / sur % |" if paper else ""
    lines = [head, "|" + "---|" * (10 if paper else 9)]
    for r in rows:
        line = (f"| {r['dataset']} | {r['method']} | {r['d1_all']:.2f} | {r['d1_cen']:.2f} | {r['d1_sur']:.2f} "
                f"| {r['epe_all']:.2f} | {r['epe_cen']:.2f} | {r['epe_sur']:.2f} | {r['ms_per_pair']:.0f} |")
        lines.append(line + (f" {_paper_cell(r)} |" if paper else ""))
    return "\n".join(lines)


def paper_findings(rows: list[dict], stereo: str = "learned") -> list[str]:
    """The paper's findings (issue: trained models, target 1) checked on one dataset's rows, with the models'
    own stereo source; one line per finding with the numbers, or nothing when a mode is missing."""
    by = {r["method"]: r for r in rows}
    need = [f"{m}/{stereo}" for m in ("sm", "side", "rgbd", "full")]
    if any(k not in by for k in need):
        return []
    sm, side, rgbd, full = (by[k] for k in need)
    modes = {k: r for k, r in by.items() if k.endswith(f"/{stereo}")}
    best = min(modes, key=lambda k: modes[k]["d1_all"])

    def line(ok: bool, text: str) -> str:
        return f"- {'holds' if ok else '**does not hold**'}: {text}"

    return [
        line(sm["d1_cen"] < side["d1_cen"], f"in the centre `sm` beats `side` ({sm['d1_cen']:.1f} vs {side['d1_cen']:.1f} % D1)"),
        line(side["d1_sur"] < sm["d1_sur"] and rgbd["d1_sur"] < sm["d1_sur"],
             f"in the surround `side` and `rgbd` beat `sm` ({side['d1_sur']:.1f} and {rgbd['d1_sur']:.1f} vs "
             f"{sm['d1_sur']:.1f} %)"),
        line(best == f"full/{stereo}", f"`full` has the lowest D1-all of the modes (lowest: `{best}`, "
                                       f"{modes[best]['d1_all']:.1f} %; `full` {full['d1_all']:.1f} %)"),
        line(full["d1_all"] <= 0.8 * sm["d1_all"], f"`full` D1-all <= 0.8 x `sm` ({full['d1_all']:.1f} vs "
                                                   f"0.8 x {sm['d1_all']:.1f} = {0.8 * sm['d1_all']:.1f} %)"),
    ]


def format_report(rows: list[dict], command: str, cross_validated: str | None = None) -> str:
    """The tables as the paper lays out its Tables I-VI: one table per dataset, one row per method, D1 and
    EPE over all pixels, the centre (tele FOV) and the surround, with the command that measured them; and
    ``cross_validated``, the modes search's report, first when given."""
    parts = ["# Evaluation", "", "Written by `python -m app evaluate`; reproduce with", "", "```bash", command, "```", "",
             "D1: % of labelled pixels with |d - gt| > 3 px and > 5 % of gt (a pixel without an estimate is wrong); "
             "EPE in wide pixels. cen = tele FOV, sur = the rest of the wide image. `mode/stereo` rows are fusion "
             "modes; the others are the classical baselines.", "",
             "These tables measure one fixed split. The choices (the completion's settings, the default mode, "
             "`auto`'s rule) are made by cross-validation over scene groups, per kind: "
             "[cross_validation.md](cross_validation.md) (`python -m app tune cv`).", ""]
    if cross_validated:
        parts += ["## Cross-validated, per kind (every real pair; the networks' modes on the scenes they did "
                  "not train on)", "",
                  "D1-all % (cen / sur), then the mean ± spread of the per-fold figures (KITTI 5 folds, rooms 5, "
                  "ETH3D 4, over physical scene groups); the rule rows are `auto`'s candidates, chosen by a "
                  "nested selection. The figures before each change are in cross_validation.md.", "",
                  cross_validated.strip(), ""]
    for dataset in dict.fromkeys(r["dataset"] for r in rows):
        mine = [r for r in rows if r["dataset"] == dataset]
        parts += [f"## {dataset} ({mine[0]['samples']} samples)", "", format_table(mine), ""]
        findings = paper_findings(mine)
        if findings:
            parts += ["The paper's findings (stereo=learned, as in the paper):", "", *findings, ""]
    return "\n".join(parts)


def write_cards(rows: list[dict], store: Path, command: str, cv_scores: Path | None = None) -> None:
    """Record the measured rows of every mode that uses a model in that model's manifest and card; with
    ``cv_scores`` (the modes search's per-scene scores) also the cross-validated figures per kind of those
    modes and of ``prop``, and the kinds where a mode loses to ``prop`` (metrics ``cross_validated``)."""
    from dataclasses import replace

    from app.inference.model_store import read_manifest, write_manifest
    from app.inference.model_store import latest_versions

    cv = None
    if cv_scores is not None:
        from app.fusion.tune_cv import modes_cv_figures

        cv = modes_cv_figures(cv_scores, store)
    for name, vdir in latest_versions(store).items():
        mine = [r for r in rows if "/" in r["method"]
                and name in FUSION_MODES[r["method"].split("/")[0]].models(StereoSource(r["method"].split("/")[1]))]
        if not mine:
            continue
        keep = ("dataset", "method", "d1_all", "d1_cen", "d1_sur", "epe_all", "epe_cen", "epe_sur", "samples")
        baselines = [r for r in rows if "/" not in r["method"] or r["method"].startswith("prop/classical")]
        m = read_manifest(vdir)
        metrics = dict(m.metrics)
        metrics["evaluation"] = [{k: r[k] for k in keep} for r in mine + baselines]
        metrics["evaluation_command"] = command
        if cv is not None:
            uses = [mode for mode in cv if mode in FUSION_MODES
                    and name in FUSION_MODES[mode].models(StereoSource.classical)]
            if uses:
                metrics["cross_validated"] = _cv_record(cv, uses, cv_scores)
        write_manifest(vdir, replace(m, metrics=metrics))


def _cv_record(cv: dict, modes: list[str], cv_scores: Path) -> dict:
    """The cross-validated figures of ``modes`` and ``prop`` (per kind, rounded), and where each mode loses
    to ``prop`` by more than half a point of D1-all."""
    def rounded(summary: dict) -> dict:
        return {kind: {k: round(v, 3) if isinstance(v, float) else v for k, v in figures.items()}
                for kind, figures in summary.items() if kind != "mean"}

    prop = cv["prop"]
    return {"modes": {mode: rounded(cv[mode]) for mode in ["prop", *modes]},
            "loses_to_prop_on": {mode: [k for k in prop if k != "mean" and cv[mode][k]["d1_all"] > prop[k]["d1_all"] + 0.5]
                                 for mode in modes},
            "command": f"python -m app tune cv --root ../shared/realstereo --search modes --out {cv_scores}"}


def evaluate_cli(args) -> int:
    modes = list(FUSION_MODES) if args.modes == "all" else [m.strip() for m in args.modes.split(",")]
    unknown = [m for m in modes if m not in FUSION_MODES]
    if unknown:
        raise SystemExit(f"error: unknown mode(s) {unknown}; choose from {', '.join(FUSION_MODES)}")
    stereos = [StereoSource(s.strip()) for s in args.stereo.split(",")]
    rows = evaluate(args.dataset or ["synth-test", "motorcycle"], modes, stereos, args.store, args.n, args.hw,
                    args.split, args.per_scene, getattr(args, "backend", "torch"), getattr(args, "onnx_cache", None))
    import shlex

    command = "python -m app " + " ".join(shlex.quote(a) for a in args.argv)
    print(format_table(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    if args.markdown:
        cross_validated = None
        if getattr(args, "cv_scores", None):
            from app.fusion.tune_cv import modes_report

            cross_validated = modes_report(args.cv_scores, args.store)
        args.markdown.write_text(format_report(rows, command, cross_validated))
    if args.write_cards:
        write_cards(rows, args.store, command, getattr(args, "cv_scores", None))
    return 0
