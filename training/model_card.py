"""Write a model folder's MODEL_CARD.md from what was measured, not from memory.

    python -m training.model_card --model models/hairnet-v1 --eval runs/eval/hairnet-v1 \
        --train-data data/train --test-data data/test [--notes notes.md]

Reads `model.json` (configuration, training summary, parity, file sizes), the evaluation's
`table2.json` / `table2.md`, the datasets' `meta.json`, and optional extra notes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _meta(folder: str | None) -> dict:
    if not folder or not (Path(folder) / "meta.json").exists():
        return {}
    meta = json.loads((Path(folder) / "meta.json").read_text())
    meta["shards"] = len(list(Path(folder).glob("shard-*.npz")))
    return meta


HARDWARE = "2 CPU cores (Intel Xeon or AMD EPYC, AVX-512), PyTorch CPU, shared with other work"


def data_source(meta: dict) -> str:
    """A shard folder's source as the card names it: the generator's version, or real
    hair models (`training.synth.usc`, generator_version "real")."""
    version = meta.get("generator_version")
    # the literal of training.synth.usc.REAL: importing it would load the renderer
    if version == "real":
        return "real hair models (training.synth.usc)"
    return f"generator v{version}"


def training_sets(data_dir: str | None, cfg: dict, meta: dict) -> str:
    """The training set as the card's table names it: one shard folder (`meta` is its
    meta.json), or several mixed ("a,b,c", each folder's meta read here) with the cap
    that took the first `max_hairstyles` training hairstyles of each."""
    folders = [f for f in (data_dir or "").split(",") if f]
    if len(folders) <= 1:
        recipe = meta.get("recipe", {})
        return (
            f"`{data_dir}`: seed {recipe.get('seed')}, {meta.get('shards', '?')} shards × "
            f"{recipe.get('shard_size', '?')} hairstyles × {recipe.get('views', '?')} views, "
            f"{data_source(meta)}"
        )
    parts = []
    for folder in folders:
        m = _meta(folder)
        parts.append(f"`{folder}` ({data_source(m)}, seed {m.get('recipe', {}).get('seed')})")
    cap = cfg.get("max_hairstyles") or 0
    each = f"the first {cap:,} training hairstyles of each" if cap else "all of each"
    return "mixed: " + ", ".join(parts) + f"; {each}"


def card(
    model: Path,
    eval_dir: Path,
    train_data: str | None,
    test_data: str | None,
    notes: str = "",
    extra: dict[str, Path] | None = None,
    hardware: str = HARDWARE,
) -> str:
    """The card's Markdown. extra : heading → folder of another evaluation (table2.md, and
    fit.md when `--fit` ran) to add after the main one."""
    info = json.loads((model / "model.json").read_text())
    table = (eval_dir / "table2.md").read_text() if (eval_dir / "table2.md").exists() else ""
    result = json.loads((eval_dir / "table2.json").read_text()) if table else {}
    tr = info.get("training", {})
    cfg = tr.get("config", {})
    train_meta, test_meta = _meta(train_data), _meta(test_data)
    rows = result.get("rows", {})
    ratio = ""
    model_rows = [k for k in rows if k not in ("nearest neighbour", "ground truth")]
    if model_rows and "nearest neighbour" in rows:
        h, n = rows[model_rows[0]], rows["nearest neighbour"]
        parts = []
        for key, label in (
            ("pos_visible_mse_m2", "visible"),
            ("pos_invisible_mse_m2", "invisible"),
        ):
            if key in h and key in n and n[key] > 0:
                parts.append(f"{label} {h[key] / n[key]:.2f}")
        if parts:
            ratio = "Model / NN position error (mean squared distance): " + ", ".join(parts)
            ratio += " (the paper: visible 0.52, invisible 0.66)."
    sizes = info.get("sizes_bytes", {})
    fp32 = sum(v for k, v in sizes.items() if not k.startswith("int8/") and k.endswith(".onnx"))
    int8 = sum(v for k, v in sizes.items() if k.startswith("int8/"))
    hours = (tr.get("train_seconds") or 0) / 3600
    lines = [
        f"# Model card: {info['name']} {info.get('version', '')}",
        "",
        "HairNet (Zhou et al., ECCV 2018): one 3×256×256 orientation image (SPEC §5) → a",
        "512-d latent code → 32×32 strand features → 100-point strands relative to the roots",
        "of the project's scalp grid, at any density (the features are upsampled on the scalp).",
        "",
        "## Configuration",
        "",
        "| what | value |",
        "|---|---|",
        f"| network | {json.dumps(info.get('config', {}))} |",
        f"| parameters | {info.get('params', 0) / 1e6:.2f} M |",
        f"| files | fp32 ONNX {fp32 / 1e6:.1f} MB; small variant (`int8/`) {int8 / 1e6:.1f} MB |",
        f"| loss | position + {cfg.get('lambda_curv', 1.0)}·curvature + "
        f"{cfg.get('lambda_collision', 1e-4)}·collision; visibility weights "
        f"{cfg.get('visible_weight', 10)} / {cfg.get('invisible_weight', 0.1)} |",
        f"| optimiser | AdamW, peak lr {cfg.get('lr')}, {cfg.get('lr_schedule')} schedule, "
        f"batch {cfg.get('batch_size')}, bf16 autocast {cfg.get('bf16')}, "
        f"channels_last {cfg.get('channels_last')} |",
        "",
        "## Training",
        "",
        "| what | value |",
        "|---|---|",
        "| data | the project's procedural hair generator (`training.synth`, no real hair "
        "database is reachable here) |",
        f"| training set | {training_sets(tr.get('data_dir'), cfg, train_meta)} |",
        f"| test set | `{test_data}`: seed {test_meta.get('recipe', {}).get('seed')}, "
        f"{test_meta.get('recipe', {}).get('count')} hairstyles × "
        f"{test_meta.get('recipe', {}).get('views')} views, never seen in training |",
        f"| steps | {tr.get('step')} ({tr.get('images_seen')} images seen) |",
        f"| wall time | {hours:.2f} h of training |",
        f"| started from | {_lineage(info)} |",
        f"| hardware | {hardware} |",
        f"| best validation position error | {tr.get('best_val_pos_err_m')} (mean distance, m) |",
        "",
        "## Export",
        "",
        f"fp32 ONNX against PyTorch, max abs error: "
        f"{max((info.get('parity_fp32_max_abs') or {'-': 0}).values()):.1e}. "
        f"Small variant: `{json.dumps(info.get('small_variant', {}))}`.",
        "",
        *view_head_section(info),
        "## Evaluation (the paper's Table 2, absolute metres)",
        "",
        *([MIRRORED_NOTE, ""] if any(k.endswith(", mirror-averaged") for k in rows) else []),
        table or "(not evaluated)",
        ratio,
        "",
    ]
    if (model / ANSWERS).exists():  # written by training.answer_montage (`make card`)
        lines += [ANSWERS_NOTE, "", f"![answers beside the truth]({ANSWERS})", ""]
    if (eval_dir / "fit.md").exists():
        lines += ["### With the fitting stage", "", (eval_dir / "fit.md").read_text(), ""]
    for heading, folder in (extra or {}).items():
        for name in ("table2.md", "fit.md"):
            if (folder / name).exists():
                lines += [f"### {heading}" + (" (fitting)" if name == "fit.md" else ""), ""]
                lines += [(folder / name).read_text(), ""]
    if notes:
        lines += ["## Notes", "", notes.strip(), ""]
    return "\n".join(lines)


ANSWERS = "answers.png"
ANSWERS_NOTE = (
    "What the answers look like (`python -m training.answer_montage`): per class of the "
    "test split, its median hairstyle by error, the input, the true strands and the "
    "service's default answer, each from the front, side and back."
)

MIRRORED_NOTE = (
    "`HairNet` is the network's own answer; `HairNet, mirror-averaged` is what the service "
    "answers by default (`mirror=true`): the mean of that answer and the answer to the "
    "mirror image, mirrored back (docs/SERVICE.md, Mirror averaging)."
)


def view_head_section(info: dict) -> list[str]:
    """The card's lines on the view head (`training.view_head`), from model.json's
    `view_head` block; none when the folder has no head."""
    head = info.get("view_head")
    if not head:
        return []
    lines = [
        "## The view head",
        "",
        f"`view_head.npz` reads an orientation upload's view from its code and label "
        f"(`service.inference.view_head`): trained on this encoder's codes of "
        f"{head['samples']} views of `{head['data']}` (train split), {head['epochs']} epochs, "
        f"{head['seconds']} s in all. On {head['val_samples']} views of its held-out "
        "hairstyles, mean (median) absolute error, against the label search it replaces:",
        "",
        "| parameter | view head | label search |",
        "| --- | ---: | ---: |",
    ]
    for name, e in head["val_errors"].items():
        s = head["label_search_val_errors"][name]
        unit = "°" if name.startswith("r") else " m"
        lines.append(
            f"| {name} | {e['mean']:.3g}{unit} ({e['median']:.3g}) | "
            f"{s['mean']:.3g}{unit} ({s['median']:.3g}) |"
        )
    return [*lines, ""]


def _lineage(info: dict) -> str:
    chain = info.get("lineage") or []
    if not chain:
        return "random weights"
    parts = [
        f"{c.get('name')} {c.get('version')} ({c.get('step')} steps, "
        f"{(c.get('train_seconds') or 0) / 3600:.2f} h, `{c.get('data_dir')}`)"
        for c in chain
    ]
    tr = info.get("training", {})
    total = (tr.get("total_train_seconds") or 0) / 3600
    return " → ".join(parts) + f"; in all {total:.2f} h, {tr.get('total_images_seen')} images seen"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m training.model_card", description=__doc__)
    p.add_argument("--model", required=True, help="model folder with model.json")
    p.add_argument("--eval", required=True, help="folder with table2.json / table2.md")
    p.add_argument("--train-data", help="training shard folder (for its meta.json)")
    p.add_argument("--test-data", help="test shard folder (for its meta.json)")
    p.add_argument("--notes", help="a Markdown file appended as Notes")
    p.add_argument("--extra-eval", action="append", default=[], metavar="HEADING=DIR",
                   help="another evaluation folder to add under its own heading")  # fmt: skip
    p.add_argument("--hardware", default=HARDWARE, help="what the training ran on")
    a = p.parse_args(argv)
    notes = Path(a.notes).read_text() if a.notes else ""
    extra = {}
    for item in a.extra_eval:
        heading, sep, folder = item.partition("=")
        if not sep:
            p.error(f"--extra-eval wants HEADING=DIR, got {item!r}")
        extra[heading] = Path(folder)
    text = card(Path(a.model), Path(a.eval), a.train_data, a.test_data, notes, extra, a.hardware)
    (Path(a.model) / "MODEL_CARD.md").write_text(text)
    print(f"wrote {Path(a.model) / 'MODEL_CARD.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
