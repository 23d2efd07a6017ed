"""Train HairNet on dataset shards.

Single process (CPU, or one GPU with device=cuda):

    python -m training.train --config configs/cpu-half.json
    python -m training.train --config configs/cpu-half.json --max-minutes 60 --batch_size 16
    python -m training.train --config configs/cpu-half.json --resume     # continue out_dir
    python -m training.train --config configs/cpu-half.json --init models/hairnet-v1

`--init FOLDER` starts from the weights of a shipped model folder (its three ONNX graphs,
`training.onnx_weights`) with a fresh optimiser and schedule: the shipped model is the
resume point between machines, where checkpoints are not kept. The folder's model.json
fixes the network configuration; a config or command line that asks for another is refused,
unless it only grows the hidden channels (`width`, `feature_channels`, `mlp_hidden`): then
the shipped network is widened first without changing what it computes (`training.widen`).
The starting weights are validated first (step 0), so a chunk's best checkpoint is never
worse than where it started.

`--ema_decay D` (> 0) keeps an exponential moving average of the weights (D a step) while
the raw weights train on; it smooths out the step-to-step noise that a restarted schedule
adds. Both are validated; the better of the two is what ckpt-best keeps (its "kept" says
which), so the average is exported only where it measures better.

Any config key can be overridden as `--key value` (dashes or underscores; a bare `--flag`
sets a bool to true); unknown keys are refused. The resolved config is saved in every
checkpoint, and `--resume` rebuilds the network from the checkpoint's model arguments.

Distributed data parallel, one process per rank, under torchrun (gloo on CPU, nccl on GPU):

    torchrun --standalone --nproc_per_node=4 -m training.train --config configs/paper.json \
        --device cuda

Every rank sees its own 1/world slice of each epoch's shuffled order (EpochSampler);
batch_size is per rank; rank 0 alone logs, validates and writes checkpoints; every rank
holds the whole training set in RAM (16.5 GB for 10,000 hairstyles × 4 views), so on one
machine prefer threads (num_threads) to ranks. torchrun sets OMP_NUM_THREADS=1, but
num_threads from the config wins. `--resume` takes the config from the checkpoint and
applies only the command line's `--key value` overrides. Only the single-process CPU path
is covered by tests (a 2-rank gloo run on the smoke config was checked by hand).

The run directory `out_dir` gets:
    log.jsonl        one JSON object per log line (train) and per validation (val)
    ckpt-latest.pt   every ckpt_interval steps and at the end (time budget, SIGTERM, max_steps)
    ckpt-best.pt     the lowest validation position error so far (with ema_decay: of the
                     average and the raw weights); ckpt-latest.pt holds the raw ones and
                     the average

Speed: docs/SPEC.md §10 (2 threads, forward + backward + Adam, batch 32); channels_last +
bf16 trains several times faster than fp32, at paper size as at half width on 128 px.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import sys
import time
from contextlib import nullcontext
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch

from .data import EpochSampler, ShardDataset, ShardSets, image_to_float, make_loader, open_shards
from .losses import HairLoss
from .model import HairNet, ModelConfig
from .onnx_weights import from_model_folder, load_onnx_weights, model_config
from .widen import GROWS, can_widen, widen

MODEL_KEYS = tuple(f.name for f in fields(ModelConfig))


@dataclass
class TrainConfig:
    # data
    # shard folder (docs/ARCHITECTURE.md), or several comma-separated: their hairstyles mixed
    data_dir: str = "data/train"
    init: str = ""  # model folder whose ONNX weights start a new run ("" = random init)
    val_fraction: float = 0.05  # share of hairstyles held out, by seed hash
    max_hairstyles: int = 0  # 0 = all; else load only the first N of each split and folder
    max_val_hairstyles: int = 0  # 0 = as max_hairstyles; a cap of the validation split alone
    flip: bool = True  # mirror x ↔ −x augmentation, half the samples (in the workers)
    num_workers: int = 1  # DataLoader workers (data is in RAM: one is plenty)
    # model (→ ModelConfig; see its comments)
    image_size: int = 256
    width: float = 1.0
    z_dim: int = 512
    feature_channels: int = 512
    mlp_hidden: int = 512
    # loss (paper eq. 1–5)
    use_visibility: bool = True  # false: every point weighs 1 (ablation)
    visible_weight: float = 10.0
    invisible_weight: float = 0.1
    lambda_curv: float = 1.0
    lambda_collision: float = 1e-4
    # optimiser: Adam(W)
    batch_size: int = 32  # per rank
    lr: float = 1e-4  # peak learning rate
    min_lr: float = 1e-6  # cosine floor
    lr_schedule: str = "cosine"  # cosine | step | constant (all after linear warmup)
    warmup_steps: int = 200
    step_every: int = 20_000  # step schedule: multiply by step_gamma every this many steps
    step_gamma: float = 0.5
    weight_decay: float = 0.0
    beta1: float = 0.9
    beta2: float = 0.999
    grad_clip: float = 1.0  # 0 = off
    # > 0: the weights' exponential moving average (this decay a step) beside the raw
    # weights; both are validated and the better is kept as the best and exported
    ema_decay: float = 0.0
    max_steps: int = 100_000
    # system
    device: str = "cpu"  # cpu | cuda
    num_threads: int = 2  # torch.set_num_threads (intra-op) per process
    channels_last: bool = False  # NHWC memory format; with bf16 the fast CPU path
    bf16: bool = False  # bfloat16 autocast for forward and backward (loss in fp32)
    seed: int = 1337
    # logging, validation, checkpoints
    out_dir: str = "runs/default"
    log_interval: int = 10  # steps between log lines
    eval_interval: int = 500  # steps between validations
    eval_samples: int = 256  # validation samples (the same ones every time)
    ckpt_interval: int = 500  # steps between ckpt-latest.pt saves
    max_minutes: float = 0.0  # time budget of this invocation; 0 = none
    progress: bool = True  # tqdm progress bar

    def model_config(self) -> ModelConfig:
        return ModelConfig(**{k: getattr(self, k) for k in MODEL_KEYS})


# ------------------------------------------------------------------------------ config parsing
def _parse_value(typ: type, text: str):
    if typ is bool:
        if text.lower() in ("1", "true", "yes", "on"):
            return True
        if text.lower() in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"not a bool: {text!r}")
    return typ(text)


def parse_args(argv: list[str]) -> tuple[TrainConfig, bool, dict]:
    """`--config FILE`, `--resume`, and `--key value` overrides → (config, resume, overrides).

    The JSON file is applied first, then the overrides; both refuse unknown keys.
    """
    types = {f.name: f.type for f in fields(TrainConfig)}
    types = {k: {"int": int, "float": float, "str": str, "bool": bool}[t] for k, t in types.items()}
    values: dict = {}
    resume = False
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg in ("-h", "--help"):
            keys = "\n".join(
                f"  --{f.name} ({types[f.name].__name__}, default {f.default!r})"
                for f in fields(TrainConfig)
            )
            raise SystemExit(f"{__doc__}\nConfig keys:\n{keys}")
        if not arg.startswith("--"):
            raise SystemExit(f"unexpected argument {arg!r}")
        key, _, inline = arg[2:].partition("=")
        key = key.replace("-", "_")
        if key == "resume":
            resume, i = True, i + 1
            continue
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if key == "config":
            text = inline or nxt
            if text is None:
                raise SystemExit("--config needs a file")
            data = json.loads(Path(text).read_text())
            unknown = sorted(set(data) - set(types))
            if unknown:
                raise SystemExit(f"unknown config keys in {text}: {', '.join(unknown)}")
            values.update(data)
            i += 1 if inline else 2
            continue
        if key not in types:
            raise SystemExit(f"unknown config key --{key}")
        if inline:
            text, i = inline, i + 1
        elif types[key] is bool and (nxt is None or nxt.startswith("--")):
            text, i = "true", i + 1
        elif nxt is None:
            raise SystemExit(f"--{key} needs a value")
        else:
            text, i = nxt, i + 2
        values[key] = _parse_value(types[key], text)
        values.setdefault("_cli", set()).add(key)
    overrides = {k: values[k] for k in values.pop("_cli", set())}
    return TrainConfig(**values), resume, overrides


# ------------------------------------------------------------------------------ helpers
def learning_rate(cfg: TrainConfig, step: int, elapsed_minutes: float = 0.0) -> float:
    """The rate at `step`. With a time budget (`max_minutes`) the cosine runs on whichever
    is further along, steps or minutes, so a chunk on a slow or shared machine still ends
    annealed instead of being cut off at a high rate."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    if cfg.lr_schedule == "constant":
        return cfg.lr
    if cfg.lr_schedule == "step":
        return cfg.lr * cfg.step_gamma ** (step // cfg.step_every)
    if cfg.lr_schedule == "cosine":
        t = (step - cfg.warmup_steps) / max(1, cfg.max_steps - cfg.warmup_steps)
        if cfg.max_minutes > 0:
            t = max(t, elapsed_minutes / cfg.max_minutes)
        t = min(1.0, t)
        return cfg.min_lr + 0.5 * (1.0 + math.cos(math.pi * t)) * (cfg.lr - cfg.min_lr)
    raise ValueError(f"unknown lr_schedule {cfg.lr_schedule!r}")


def to_device(batch: dict, device: str, channels_last: bool) -> dict:
    out = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
    image = image_to_float(out["image"])  # (B, 3, 256, 256) float32
    if channels_last:
        image = image.contiguous(memory_format=torch.channels_last)
    out["image"] = image
    return out


def autocast(cfg: TrainConfig):
    if not cfg.bf16:
        return nullcontext()
    return torch.autocast(device_type=cfg.device.split(":")[0], dtype=torch.bfloat16)


@torch.no_grad()
def evaluate(
    model: HairNet, criterion: HairLoss, data: ShardDataset | ShardSets, cfg: TrainConfig
) -> dict:
    """Loss and position error in metres on eval_samples validation samples, spread evenly
    over the split (the same ones every time; every mixed-in folder gets its share).

    pos_err : mean distance of predicted and true points (valid cells, all 100 points);
    pos_err_visible / pos_err_invisible : the same over visible / invisible points.
    """
    model.eval()
    n = min(cfg.eval_samples, len(data))
    sums: dict[str, float] = {}
    counts = {"vis": 0.0, "inv": 0.0}
    mask = criterion.mask  # (32, 32) bool
    spread = np.linspace(0, len(data) - 1, n).round().astype(int)  # (n,) distinct samples
    for lo in range(0, n, cfg.batch_size):
        idx = spread[lo : lo + cfg.batch_size]
        batch = to_device(
            torch.utils.data.default_collate([data[i] for i in idx]), cfg.device, cfg.channels_last
        )
        with autocast(cfg):
            positions, curvatures = model(batch["image"])
        terms = criterion(
            positions, curvatures, batch["offsets"], batch["curvatures"], batch["visibility"]
        )
        for k, v in terms.items():
            sums[k] = sums.get(k, 0.0) + v.item() * len(idx)
        b = len(idx)
        pred = positions.float().view(b, 100, 3, *positions.shape[2:])  # (b, 100, 3, 32, 32)
        dist = (pred - batch["offsets"]).square().sum(2).sqrt()  # (b, 100, 32, 32), metres
        vis = batch["visibility"] & mask
        inv = ~batch["visibility"] & mask
        sums["d_vis"] = sums.get("d_vis", 0.0) + dist[vis].sum().item()
        sums["d_inv"] = sums.get("d_inv", 0.0) + dist[inv].sum().item()
        counts["vis"] += vis.sum().item()
        counts["inv"] += inv.sum().item()
    model.train()
    out = {k: sums[k] / n for k in ("loss", "pos", "curv", "collision")}
    total = counts["vis"] + counts["inv"]
    out["pos_err"] = (sums["d_vis"] + sums["d_inv"]) / max(total, 1.0)
    out["pos_err_visible"] = sums["d_vis"] / max(counts["vis"], 1.0)
    out["pos_err_invisible"] = sums["d_inv"] / max(counts["inv"], 1.0)
    return out


def save_checkpoint(path: Path, state: dict) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)  # atomic: a killed run never leaves half a checkpoint


# ------------------------------------------------------------------------------ training
def train(cfg: TrainConfig, resume: bool = False, overrides: dict | None = None) -> dict:
    """Run (or continue) one training; returns the final summary dict."""
    t_start = time.time()
    # -------------------------------------------------------------- distributed setup
    ddp = int(os.environ.get("RANK", -1)) != -1
    if ddp:
        import torch.distributed as dist

        rank, world = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
        local_rank = int(os.environ["LOCAL_RANK"])
        if cfg.device.startswith("cuda"):
            cfg.device = f"cuda:{local_rank}"
            torch.cuda.set_device(cfg.device)
        dist.init_process_group(backend="nccl" if cfg.device.startswith("cuda") else "gloo")
    else:
        rank, world = 0, 1
    master = rank == 0
    out_dir = Path(cfg.out_dir)

    # -------------------------------------------------------------- resume: checkpoint wins
    ckpt = None
    if resume:
        path = out_dir / "ckpt-latest.pt"
        if not path.exists():
            raise SystemExit(f"--resume: no checkpoint at {path}")
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        saved = TrainConfig(**ckpt["config"])
        for k, v in (overrides or {}).items():
            if k in MODEL_KEYS and v != getattr(saved, k):
                raise SystemExit(f"--resume: {k} is fixed by the checkpoint ({getattr(saved, k)})")
            setattr(saved, k, v)
        cfg = saved
        if ddp and cfg.device.startswith("cuda"):
            cfg.device = f"cuda:{int(os.environ['LOCAL_RANK'])}"

    torch.set_num_threads(cfg.num_threads)
    torch.manual_seed(cfg.seed)
    random.seed(cfg.seed)
    np.random.seed(cfg.seed)
    if master:
        out_dir.mkdir(parents=True, exist_ok=True)

    # -------------------------------------------------------------- data
    max_h = cfg.max_hairstyles or None
    max_val = cfg.max_val_hairstyles or max_h
    train_data = open_shards(cfg.data_dir, "train", cfg.val_fraction, max_h)
    val_data = open_shards(cfg.data_dir, "val", cfg.val_fraction, max_val) if master else None
    sampler = EpochSampler(len(train_data), cfg.seed, rank, world, flip=cfg.flip)
    loader = make_loader(train_data, cfg.batch_size, sampler, cfg.num_workers)
    steps_per_epoch = sampler.per_rank // cfg.batch_size
    if steps_per_epoch == 0:
        raise SystemExit(f"{len(train_data)} training samples < batch_size × world")

    # -------------------------------------------------------------- model, loss, optimiser
    model = None
    if cfg.init and ckpt is None:
        shipped = model_config(cfg.init)
        if shipped == cfg.model_config():
            model = load_onnx_weights(HairNet(cfg.model_config()), cfg.init)
            how = "the weights"
        elif can_widen(shipped, cfg.model_config()):  # the same function, more channels
            model = widen(from_model_folder(cfg.init), cfg.model_config(), seed=cfg.seed).train()
            how = "the weights, widened (training.widen),"
        else:
            raise SystemExit(
                f"--init {cfg.init}: its network is {asdict(shipped)}, "
                f"the config asks for {asdict(cfg.model_config())} "
                f"(a network may only grow in {', '.join(GROWS)})"
            )
        if master:
            print(f"initialised from {how} of {cfg.init}", file=sys.stderr)
    if model is None:
        model = HairNet(cfg.model_config())
    model = model.to(cfg.device)
    if cfg.channels_last:
        model = model.to(memory_format=torch.channels_last)
    criterion = HairLoss(
        cfg.use_visibility, cfg.visible_weight, cfg.invisible_weight,
        cfg.lambda_curv, cfg.lambda_collision,
    ).to(cfg.device)  # fmt: skip
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=cfg.lr, betas=(cfg.beta1, cfg.beta2),
        weight_decay=cfg.weight_decay,
    )  # fmt: skip
    step, best_val, images_seen, train_seconds = 0, float("inf"), 0, 0.0
    last_val: dict = {}
    ema = None
    if cfg.ema_decay > 0:
        from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

        ema = AveragedModel(model, multi_avg_fn=get_ema_multi_avg_fn(cfg.ema_decay))
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        if ema is not None and "ema" in ckpt:
            ema.load_state_dict(ckpt["ema"])
        optimizer.load_state_dict(ckpt["optimizer"])
        step, best_val = ckpt["step"], ckpt["best_val"]
        images_seen, train_seconds = ckpt["images_seen"], ckpt["train_seconds"]
        last_val = ckpt.get("val", {})
        torch.set_rng_state(ckpt["rng"]["torch"])
        np.random.set_state(ckpt["rng"]["numpy"])
        random.setstate(ckpt["rng"]["python"])
        ckpt = None  # free the memory
    raw_model = model
    if ddp:
        from torch.nn.parallel import DistributedDataParallel as DDP

        local = [int(os.environ["LOCAL_RANK"])] if cfg.device.startswith("cuda") else None
        model = DDP(model, device_ids=local)
    if master:
        n = raw_model.num_params()
        print(f"HairNet: {n / 1e6:.2f} M parameters; {train_data.describe()}", file=sys.stderr)
        print(f"val: {val_data.describe()}", file=sys.stderr)
        (out_dir / "config.json").write_text(json.dumps(asdict(cfg), indent=2) + "\n")

    def weights() -> torch.nn.Module:
        """The weights `pos_err` in the log measures: the average with ema_decay."""
        return ema.module if ema is not None else raw_model

    def state(model_weights: torch.nn.Module) -> dict:
        return {
            "model": model_weights.state_dict(),
            "ema": ema.state_dict() if ema is not None else None,
            "optimizer": optimizer.state_dict(),
            "model_args": asdict(cfg.model_config()),
            "config": asdict(cfg),
            "step": step,
            "best_val": best_val,
            "val": last_val,
            "images_seen": images_seen,
            "train_seconds": train_seconds,
            "rng": {
                "torch": torch.get_rng_state(),
                "numpy": np.random.get_state(),
                "python": random.getstate(),
            },
        }

    log = (out_dir / "log.jsonl").open("a") if master else None

    def write_log(entry: dict) -> None:
        if log is not None:
            log.write(json.dumps(entry) + "\n")
            log.flush()

    # a SIGTERM (scheduler, Ctrl-C in a wrapper) ends the run cleanly with a checkpoint
    stop = {"flag": False}
    old_handler = signal.signal(signal.SIGTERM, lambda *_: stop.update(flag=True))

    def validate() -> None:
        nonlocal best_val, last_val
        last_val = evaluate(weights(), criterion, val_data, cfg)
        which = "average" if ema is not None else "raw"
        extra, candidates = {}, [(last_val["pos_err"], weights(), which)]
        if ema is not None:  # the raw weights beside their average: what averaging buys
            extra["raw_pos_err"] = evaluate(raw_model, criterion, val_data, cfg)["pos_err"]
            candidates.append((extra["raw_pos_err"], raw_model, "raw"))
        write_log({"kind": "val", "step": step, "time": time.time(), **last_val, **extra})
        err, kept, which = min(candidates, key=lambda c: c[0])
        if err < best_val:
            best_val = err
            save_checkpoint(out_dir / "ckpt-best.pt", {**state(kept), "kept": which})

    # -------------------------------------------------------------- the loop
    bar = None
    if master and cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.max_steps, initial=step, dynamic_ncols=True, desc="train")
    if master and cfg.init and step == 0:
        validate()  # the starting point: the chunk's best must beat it to be kept
    model.train()
    reason = "max_steps"
    t_log, img_log = time.time(), 0
    while step < cfg.max_steps:
        epoch, offset = divmod(step, steps_per_epoch)
        sampler.set_epoch(epoch, offset * cfg.batch_size)
        for raw in loader:
            t0 = time.time()
            batch = to_device(raw, cfg.device, cfg.channels_last)
            lr = learning_rate(cfg, step, (time.time() - t_start) / 60.0)
            for group in optimizer.param_groups:
                group["lr"] = lr
            with autocast(cfg):
                positions, curvatures = model(batch["image"])  # (B,300,32,32), (B,100,32,32)
            terms = criterion(
                positions, curvatures, batch["offsets"], batch["curvatures"], batch["visibility"]
            )
            optimizer.zero_grad(set_to_none=True)
            terms["loss"].backward()
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            optimizer.step()
            if ema is not None:
                ema.update_parameters(raw_model)
            step += 1
            images_seen += cfg.batch_size * world
            img_log += cfg.batch_size * world
            train_seconds += time.time() - t0

            if master and (step % cfg.log_interval == 0 or step == cfg.max_steps):
                now = time.time()
                speed = img_log / max(now - t_log, 1e-9)
                t_log, img_log = now, 0
                entry = {k: round(v.item(), 8) for k, v in terms.items()}
                write_log({"kind": "train", "step": step, "lr": lr, "img_s": speed, **entry})
                if bar is not None:
                    bar.set_postfix(loss=f"{entry['loss']:.3e}", img_s=f"{speed:.1f}")
            if bar is not None:
                bar.update(1)
            if master and step % cfg.eval_interval == 0:
                validate()
            if master and step % cfg.ckpt_interval == 0:
                save_checkpoint(out_dir / "ckpt-latest.pt", state(raw_model))

            over_time = cfg.max_minutes > 0 and time.time() - t_start > 60.0 * cfg.max_minutes
            if ddp:  # every rank must leave the loop at the same step
                flag = torch.tensor([float(over_time or stop["flag"])], device=cfg.device)
                torch.distributed.all_reduce(flag)
                over_time = flag.item() > 0
            if over_time or stop["flag"]:
                reason = "time budget" if over_time else "SIGTERM"
                break
            if step >= cfg.max_steps:
                break
        if reason != "max_steps":
            break

    # -------------------------------------------------------------- the end: always a checkpoint
    if bar is not None:
        bar.close()
    summary = {"step": step, "reason": reason}
    if master:
        if step % cfg.eval_interval != 0:
            validate()
        save_checkpoint(out_dir / "ckpt-latest.pt", state(raw_model))
        summary.update(best_val_pos_err=best_val, images_seen=images_seen, val=last_val)
        summary["train_seconds"] = train_seconds
        write_log({"kind": "end", "time": time.time(), **summary})
        log.close()
        print(f"stopped at step {step} ({reason}); val {last_val}", file=sys.stderr)
    signal.signal(signal.SIGTERM, old_handler)
    if ddp:
        torch.distributed.destroy_process_group()
    return summary


def main(argv: list[str] | None = None) -> None:
    cfg, resume, overrides = parse_args(sys.argv[1:] if argv is None else argv)
    train(cfg, resume, overrides)


if __name__ == "__main__":
    main()
