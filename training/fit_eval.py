"""The fitting stage measured on test shards, with and without it (issue 13).

For every (hairstyle, view) sample the service's own model (onnxruntime) and
reconstruction (`service.reconstruct`) answer at 32×32 (the grid's valid cells), once
unfitted and once fitted in the sample's own view (`views` of the shard), and:

    iou : silhouette IoU of the answer's strands drawn in that view as training renders
        draw them (z-buffered segments, only hair in front of the body, 3×3 close) and
        the input's hair label;
    orientation_deg : mean undirected angle between the drawn strands' directions and the
        input's over the pixels both cover (HairStep's HairSale);
    visible_m / invisible_m : Table 2's mean position error (metres, absolute points)
        against the ground truth, split by the shard's SPEC §4 visibility.

The ground truth's own strands (at the same 32×32 roots) drawn the same way give the
reprojection metrics' floor: the input was rendered from the generator's dense strands,
so even the true guide strands do not reach IoU 1 or 0°.

With `strands=N` the reprojection metrics are taken from the answer at N strands, on the
service's own grid for N (`reconstruct.density`: features upsampled, fitted with guides),
as a client asking for that density would get it; Table 2 stays at 32×32, where the
ground truth is, and so does the floor.

With `mirror_average` the network's answers are averaged with its answers to the mirror
images, mirrored back, as the service answers by default (`service.inference.mirror_average`).

`fit_metrics(model_dir, data_dir)` returns the means (and per-sample lists);
`fit_markdown(result)` writes them as a table.
"""

from __future__ import annotations

import time

import numpy as np

from hairnet import orientation
from hairnet.camera import View
from hairnet.render import body_depth
from hairnet.scalp import grid_scalp

BATCH = 8


def fit_metrics(
    model_dir: str,
    data_dir: str,
    max_samples: int | None = None,
    fit_params=None,
    strands: int | None = None,
    estimated_view: bool = False,
    mirror_average: bool = False,
) -> dict:
    """Reprojection and Table 2 errors on the test shards at `data_dir`, fit off and on
    (with `fit_params`, a `FitParams`, or the service's defaults); the reprojection at
    `strands` strands when given (module doc), else at 32×32. With `estimated_view` the
    network reads the upload's image and the fitting works in the view the service
    estimates (an upload without a `view` field: the view head, else the label search);
    the scores stay in the true view.

    returns : {"samples": N, "off": {metric: mean}, "on": {metric: mean},
        "per_sample": {"off": {metric: [...]}, "on": {...}}, "fit_ms": mean fitting time}
    """
    from service.inference import mirror_average as mirroring
    from service.inference.model import HairNetModel
    from service.reconstruct import fit, refine, reprojection
    from service.reconstruct.density import GridCache, upsample
    from service.reconstruct.view import estimate_view

    from .data import ShardDataset

    model = HairNetModel.load(model_dir, intra_op_threads=2)
    bust, scalp = model.bust, model.scalp
    probe = ShardDataset(data_dir, split="all", max_hairstyles=1)
    views_per = probe.n_views
    hairstyles = None if max_samples is None else max(1, -(-max_samples // views_per))
    ds = ShardDataset(data_dir, split="all", max_hairstyles=hairstyles)
    truth_roots = grid_scalp(bust=bust).roots.reshape(-1, 3)
    valid = np.flatnonzero(scalp.mask.reshape(-1))
    roots = scalp.roots.reshape(-1, 3)[valid].astype(np.float32)
    side = scalp.mask.shape[0]
    params, fparams = refine.RefineParams(), fit_params or fit.FitParams()
    plan = fit.plan_guides(side, side, valid, fparams)
    grid = GridCache(bust, scalp)(strands) if strands else None
    dense_plan = fit.plan_guides(grid.height, grid.width, grid.cells, fparams) if grid else None
    samples = [(h, v) for h in range(ds.n_hairstyles) for v in range(ds.n_views)]
    samples = samples[:max_samples] if max_samples is not None else samples
    per = {m: {k: [] for k in ("iou", "orientation_deg", "visible_m", "invisible_m")}
           for m in ("off", "on")}  # fmt: skip
    floor = {"iou": [], "orientation_deg": []}  # the ground truth's own strands, drawn alike
    fit_s = []

    def _answer(pos, curv, roots, cells, plan, mode, image, view, timed=True) -> np.ndarray:
        """The service's strands at `cells` (n, 100, 3), fitted when mode is 'on' (the
        fitting's time kept when `timed`)."""
        shift = None
        if mode == "on":
            t0 = time.perf_counter()
            guides = refine.absolute(pos, roots, cells, plan.strands)
            c = fit.change(plan, guides, image, view, bust, fparams)
            shift = c.as_shift()
            if timed:
                fit_s.append(time.perf_counter() - t0)
        return refine.reconstruct(
            pos, curv, roots, bust, params, phase_seed=cells, cells=cells, shift=shift
        )

    from tqdm import tqdm

    batches = range(0, len(samples), BATCH)
    for start in tqdm(batches, desc=f"fitting on {data_dir}", unit="batch", mininterval=5):
        chunk = samples[start : start + BATCH]
        raw = np.stack([ds.images[h, v] for h, v in chunk])
        # the label snapped to {0, 0.5, 1} as an uploaded orientation PNG's is
        inputs = [orientation.from_bgr8(x.transpose(1, 2, 0)) for x in raw]
        # the true view: what training feeds the network (Table 2's figures); the
        # estimated one: the upload's image, as the service feeds it and the head trained
        net_in = np.stack(inputs) if estimated_view else raw.astype(np.float32) / 255.0
        codes = model.encode(net_in)
        features = model.decode(codes)
        positions, curvatures = model.strand_decode(features)
        if grid is not None:
            dense = model.strand_decode(
                np.ascontiguousarray(upsample(features, grid.height, grid.width), np.float32)
            )
        if mirror_average:  # as the service's model worker does (strand_jobs)
            mirror_codes = model.encode(np.stack([orientation.mirror(x) for x in net_in]))
            mirror_features = model.decode(mirror_codes)
            answers = [(positions, curvatures, (side, side))]
            if grid is not None:
                answers.append((*dense, (grid.height, grid.width)))
            for pos_maps, curv_maps, shape in answers:
                maps = [
                    (
                        pos_maps[g].reshape(pos_maps.shape[1], -1),
                        curv_maps[g].reshape(curv_maps.shape[1], -1),
                    )
                    for g in range(len(chunk))
                ]
                mirroring.average(model, mirror_features, features, maps, shape)
        for g, (h, v) in enumerate(chunk):
            pos = positions[g].reshape(positions.shape[1], -1)
            curv = curvatures[g].reshape(curvatures.shape[1], -1)
            view = View.from_array(ds.views[h, v])
            image = inputs[g]
            truth = ds.offsets[h].astype(np.float32)  # (100, 3, 32, 32)
            truth = truth.reshape(truth.shape[0], 3, -1).transpose(2, 0, 1)[valid]
            truth = truth + truth_roots[valid][:, None, :]
            seen = ds.unpack_visibility(h, v).reshape(truth.shape[1], -1).T[valid]
            body = body_depth(view, bust)
            rep = reprojection.reprojection(truth, image, view, bust, body)
            floor["iou"].append(rep["iou"])
            floor["orientation_deg"].append(rep["orientation_deg"])
            fit_view = view
            if estimated_view:  # as the service estimates it: the view head, else the label
                head = model.view_head
                fit_view = estimate_view(image, bust) if head is None else head(codes[g], image)
            for mode in ("off", "on"):
                answer = _answer(pos, curv, roots, valid, plan, mode, image, fit_view, grid is None)
                if grid is not None:
                    d_pos = dense[0][g].reshape(dense[0].shape[1], -1)
                    d_curv = dense[1][g].reshape(dense[1].shape[1], -1)
                    drawn = _answer(d_pos, d_curv, grid.roots, grid.cells, dense_plan, mode,
                                    image, fit_view)  # fmt: skip
                else:
                    drawn = answer
                rep = reprojection.reprojection(drawn, image, view, bust, body)
                dist = np.linalg.norm(answer - truth, axis=-1)
                out = per[mode]
                out["iou"].append(rep["iou"])
                out["orientation_deg"].append(rep["orientation_deg"])
                out["visible_m"].append(float(dist[seen].mean()) if seen.any() else np.nan)
                out["invisible_m"].append(float(dist[~seen].mean()) if (~seen).any() else np.nan)
    means = {m: {k: float(np.nanmean(x)) for k, x in d.items()} for m, d in per.items()}
    return {
        "samples": len(samples),
        "model": str(model_dir),
        "data": str(data_dir),
        "off": means["off"],
        "on": means["on"],
        "truth": {k: float(np.nanmean(x)) for k, x in floor.items()},
        "per_sample": per,
        "fit_ms": 1000.0 * float(np.mean(fit_s)) if fit_s else 0.0,
        "strands": strands,
    }


def fit_markdown(result: dict) -> str:
    """`fit_metrics`' means as a Markdown table (fit off / on)."""
    rows = [
        ("silhouette IoU", "iou", "{:.3f}"),
        ("orientation error (°)", "orientation_deg", "{:.1f}"),
        ("visible position error (cm)", "visible_m", "{:.2f}"),
        ("invisible position error (cm)", "invisible_m", "{:.2f}"),
    ]
    drawn = f"{result['strands']} strands" if result.get("strands") else "32×32"
    lines = [
        f"Fitting on {result['samples']} test samples ({result['data']}, model "
        f"{result['model']}); fitting stage {result['fit_ms']:.1f} ms a sample; "
        f"reprojection at {drawn}, position errors at 32×32.",
        "",
        "| metric | fit off | fit on | ground truth |",
        "| --- | ---: | ---: | ---: |",
    ]
    truth = result.get("truth", {})
    for label, key, fmt in rows:
        scale = 100.0 if key.endswith("_m") else 1.0
        off, on = result["off"][key] * scale, result["on"][key] * scale
        best = fmt.format(truth[key]) if key in truth else "0" if key.endswith("_m") else ""
        lines.append(f"| {label} | {fmt.format(off)} | {fmt.format(on)} | {best} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    import argparse
    import dataclasses

    from service.reconstruct.fit_params import FitParams

    p = argparse.ArgumentParser(
        prog="python -m training.fit_eval",
        description="The fitting stage on test shards: reprojection IoU, orientation error "
        "and Table 2's visible / invisible error, fit off and on, as a Markdown table.",
    )
    p.add_argument("model", help="model folder (e.g. models/hairnet-v1)")
    p.add_argument("data", help="test shard folder (e.g. data/test-v2)")
    p.add_argument("samples", nargs="?", type=int, help="first N (hairstyle, view) samples")
    p.add_argument(
        "--strands",
        type=int,
        help="take the reprojection metrics from the answer at this many strands (the "
        "service's grid for it); default: the 32×32 grid of Table 2",
    )
    p.add_argument(
        "--estimated-view",
        action="store_true",
        help="fit in the view the service estimates for an orientation upload without a "
        "view field (the model's view head, else the label search), scored in the true view",
    )
    p.add_argument(
        "--mirror-average",
        action="store_true",
        help="average the network's answers with its mirror images', as the service does",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a FitParams field for this run (repeatable), e.g. --set extend_fraction=0; "
        "the fields are in service/reconstruct/fit_params.py",
    )
    a = p.parse_args(argv)
    fields = {f.name: f for f in dataclasses.fields(FitParams)}
    changes = {}
    for item in a.set:
        name, _, value = item.partition("=")
        if name not in fields:
            p.error(f"--set {item}: FitParams has no field {name!r} ({', '.join(fields)})")
        kind = type(getattr(FitParams(), name))
        changes[name] = value.lower() in ("1", "true", "yes") if kind is bool else kind(value)
    r = fit_metrics(a.model, a.data, a.samples, FitParams(**changes), a.strands, a.estimated_view,
                    a.mirror_average)  # fmt: skip
    if changes:
        print("FitParams changed: " + ", ".join(f"{k}={v}" for k, v in changes.items()))
    print(fit_markdown(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
