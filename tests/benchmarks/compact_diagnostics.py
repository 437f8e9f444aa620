"""Diagnostics behind the session-5 closing note on issue 5 (numbers quoted there come from these).

    PYTHONPATH=. .venv/bin/python tests/benchmarks/compact_diagnostics.py albedo-gain --train out/data/texture_train \
        --test out/data/texture_test            # how the analytic albedo's error splits; a gain fitted on true roughness
    PYTHONPATH=. .venv/bin/python tests/benchmarks/compact_diagnostics.py pbr --model assets/models \
        --data out/data/texture_test --skip 128 --limit 256     # per-target albedo MSE, true and predicted gain
    PYTHONPATH=. .venv/bin/python tests/benchmarks/compact_diagnostics.py texture --model out/runs/texture_shift \
        --data out/data/texture_train --limit 6    # a texture model against its own base, on the pairs it trained on
    PYTHONPATH=. .venv/bin/python tests/benchmarks/compact_diagnostics.py per-step --model out/runs/texture_shift \
        --data out/data/texture_train --limit 16   # a residual-shift model's z0 estimate at every step
    PYTHONPATH=. .venv/bin/python tests/benchmarks/compact_diagnostics.py sheet --models out/runs/a,out/runs/b \
        --data out/data/texture_test --skip 128 --limit 134 --out out/sheet.png --at-tile-extent
        # rows: crop | analytic | each model (20 steps, guidance 1) | x0, as eval scores them
    PYTHONPATH=. .venv/bin/python tests/benchmarks/compact_diagnostics.py brightness --models out/runs/texture_extent \
        --train out/data/texture_train --data out/data/texture_test --limit 128
        # how far each output's mean colour is from x0's, and how much of it a CNN regressor predicts
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from inference.compact.precision import bf16_is_native

LUMINANCE = np.array([0.2126, 0.7152, 0.0722], np.float32)


def targets(data: str, limit: int, skip: int = 0):
    """One record per target (pairs of a scene share it), from pairs [skip, limit)."""
    from inference.synth.shards import iter_pairs
    seen = set()
    for i, r in enumerate(iter_pairs(data, limit=limit)):
        if i >= skip and r.meta["target"] not in seen:
            seen.add(r.meta["target"])
            yield r


def linear(c):
    from inference.compact.albedo_prior import srgb_to_linear
    return srgb_to_linear(torch.from_numpy(np.asarray(c, np.float32))).numpy()


def albedo_gain(args) -> None:
    from inference.compact.albedo_prior import linear_to_srgb
    from inference.pbr_analytic import estimate_pbr

    def load(data, limit):
        rows = []
        for r in targets(data, limit):
            x0, gt = r.target["x0"], r.target["albedo"]
            a = np.asarray(estimate_pbr(x0).albedo, np.float32)
            lum = linear(x0).mean(axis=2)
            rough = float(r.target["roughness"].mean())
            feats = [1.0, rough, rough ** 2, np.log(lum.mean()), rough * np.log(lum.mean()), np.log(lum + 1e-3).std()]
            rows.append({"a": a, "gt": gt, "feats": feats, "gain": np.log(linear(gt).mean() / linear(a).mean())})
        return rows

    train, test = load(args.train, args.train_limit), load(args.test, args.limit)
    d = [r["a"] - r["gt"] for r in test]
    total, mean_part = np.mean([(e ** 2).mean() for e in d]), np.mean([(e.mean((0, 1)) ** 2).mean() for e in d])
    oracle = []
    for r in test:
        g = (r["a"] * r["gt"]).sum((0, 1)) / (r["a"] * r["a"]).sum((0, 1))
        oracle.append(((r["a"] * g - r["gt"]) ** 2).mean())
    ratios = np.exp([r["gain"] for r in train])
    print(f"{len(test)} test targets: analytic albedo MSE {total:.4f} = mean colour {mean_part:.4f} + zero-mean "
          f"{total - mean_part:.4f}; with an oracle per-channel gain {np.mean(oracle):.4f}")
    print(f"{len(train)} train targets: linear albedo/render ratio {ratios.min():.2f}..{ratios.max():.2f}, mean "
          f"{ratios.mean():.2f}, sd {ratios.std():.2f}; correlation with roughness "
          f"{np.corrcoef(ratios, [r['feats'][1] for r in train])[0, 1]:.2f}")
    w = np.linalg.lstsq(np.array([r["feats"] for r in train]), np.array([r["gain"] for r in train]), rcond=None)[0]
    for name, rows in (("train", train), ("test", test)):
        pred = np.array([r["feats"] for r in rows]) @ w
        mse = np.mean([((linear_to_srgb(torch.from_numpy(linear(r["a"]) * np.exp(p))).numpy() - r["gt"]) ** 2).mean()
                       for r, p in zip(rows, pred)])
        print(f"log-gain fitted on true roughness, {name}: albedo MSE {mse:.4f}, correlation "
              f"{np.corrcoef(pred, [r['gain'] for r in rows])[0, 1]:.2f}")


def pbr(args) -> None:
    from inference.backends.compact import load_compact
    from inference.pbr_analytic import estimate_pbr
    model, _, _ = load_compact("pbr", args.model, "cpu")
    rows = []
    for r in targets(args.data, args.limit, args.skip):
        x0, gt = r.target["x0"], r.target["albedo"]
        a = np.asarray(estimate_pbr(x0).albedo, np.float32)
        with torch.no_grad():
            c = model(torch.from_numpy(np.ascontiguousarray(x0.transpose(2, 0, 1)))[None])["albedo"][0]
        c = c.numpy().transpose(1, 2, 0)
        rows.append((((a - gt) ** 2).mean(), ((c - gt) ** 2).mean(), linear(gt).mean() / linear(a).mean(),
                     linear(c).mean() / linear(a).mean(), float(r.target["roughness"].mean()), r.meta["target"]))
        print("analytic %.4f compact %.4f  gain true %.2f predicted %.2f  roughness %.2f  %s" % rows[-1])
    m = np.array([row[:4] for row in rows])
    print(f"{len(rows)} targets: albedo MSE analytic {m[:, 0].mean():.4f}, compact {m[:, 1].mean():.4f}; "
          f"correlation of predicted with true gain {np.corrcoef(m[:, 2], m[:, 3])[0, 1]:.2f}")


def _texture_pairs(model, cfg, data: str, limit: int, skip: int = 0):
    """(crop, target, condition) per pair: texture targets rolled to the phase of the model's base (as
    --align-targets trains them), print targets as they are."""
    from inference.compact.sampling import _condition
    from inference.synth.shards import iter_pairs
    from inference.tileability import align_cyclic
    for i, r in enumerate(iter_pairs(data, limit=limit)):
        if i < skip:
            continue
        c, _ = _condition(model, r.x, 1, False)
        if cfg.kind == "print":
            yield r.x, r.target["print_on_black"], c
            continue
        phase = r.x
        if cfg.residual == "analytic":
            phase = model.to_images(model.base(c), c)[0].numpy().transpose(1, 2, 0)
        yield r.x, align_cyclic(r.target["x0"], phase), c


def texture(args) -> None:
    """A model against its own base: MSE of the base, of the one-step z0 estimate from the start of sampling,
    and of 20-step samples (guidance 1 and 1.5)."""
    from inference.backends.compact import load_compact
    from inference.compact.denoiser import make_scheduler
    from inference.compact.sampling import sample
    model, cfg, card = load_compact(args.kind, args.model, "cpu")
    scores = {"base": [], "one-step z0 at t=T": [], "20 steps, guidance 1": [], "20 steps, guidance 1.5": []}
    for x, x0, c in _texture_pairs(model, cfg, args.data, args.limit, args.skip):
        err = lambda im: float(((im - x0) ** 2).mean())
        with torch.no_grad():
            base = model.base(c)
            schedule = make_scheduler(cfg)
            zt = schedule.start(base, torch.randn(base.shape, generator=torch.Generator().manual_seed(0)))
            zin, embed = schedule.model_input(zt, torch.tensor([schedule.steps - 1]))
            one = model(zin, embed, c)
        scores["base"].append(err(model.to_images(base, c)[0].numpy().transpose(1, 2, 0)))
        scores["one-step z0 at t=T"].append(err(model.to_images(one, c)[0].numpy().transpose(1, 2, 0)))
        for g in (1.0, 1.5):
            scores[f"20 steps, guidance {g:g}"].append(err(sample(model, x, samples=1, guidance=g, seed=0,
                                                                   autocast=bf16_is_native("cpu"))[0]))
    print(f"{card.get('steps')} steps; MSE against the target over {args.limit} pairs of {args.data}:")
    for k, v in scores.items():
        print(f"  {k}: {np.mean(v):.4f}")


def per_step(args) -> None:
    """A residual-shift model's z0 estimate at each step of its process, the input built from the true z0 as
    in training (z_t = z0 + η_t(b − z0) + κ√η_t ε) and, at the top steps, from the base alone as sampling
    starts: what the network learnt at each noise level, and how much of it came from the true z0 leaking
    through z_t (MSE in the encoding's units, [-1, 1])."""
    from inference.backends.compact import load_compact
    from inference.compact.denoiser import make_scheduler
    model, cfg, card = load_compact(args.kind, args.model, "cpu")
    if cfg.process != "residual_shift":
        raise SystemExit("per-step needs a residual-shift model")
    schedule = make_scheduler(cfg)
    rows = list(_texture_pairs(model, cfg, args.data, args.limit, args.skip))
    c = torch.cat([r[2] for r in rows])
    z0 = model.encode_target(torch.from_numpy(np.stack([r[1].transpose(2, 0, 1) for r in rows])).float())
    g = torch.Generator().manual_seed(0)
    mse = lambda a: float(((a - z0) ** 2).mean())
    with torch.no_grad():
        base = model.base(c)
        print(f"{card.get('steps')} steps; {len(rows)} pairs of {args.data}; base {mse(base):.4f}")
        for t in range(schedule.steps - 1, -1, -1):
            tt = torch.full((len(rows),), t, dtype=torch.long)
            noise = torch.randn(z0.shape, generator=g)
            line = f"  t={t:2d} η={float(schedule.etas[t]):.3f}"
            for name, source in (("from z0", z0), ("from the base", base)):
                zt = schedule.add_noise(source, base, noise, tt)
                zin, embed = schedule.model_input(zt, tt)
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16_is_native("cpu")):
                    line += f"  {name} {mse(model(zin, embed, c).float()):.4f}"
            print(line + f"  (z_t itself {mse(schedule.add_noise(z0, base, noise, tt)):.4f})")


def sheet(args) -> None:
    """Outputs side by side as the harness scores them (resized to the pair size, or at their tile's extent
    with --at-tile-extent): crop | analytic | each model, 20 steps at --guidance | x0."""
    from inference.evaluation.harness import _flatten_with_extent, _to_size, at_extent_image
    from inference.synth.shards import iter_pairs
    from common.image_io import write_image
    names = ["analytic"] + [m for m in args.models.split(",") if m]
    rows = []
    for i, r in enumerate(iter_pairs(args.data, limit=args.limit)):
        if i < args.skip:
            continue
        size = r.target["x0"].shape[0]
        cells = [r.x]
        for name in names:
            options = {} if name == "analytic" else {"checkpoint": name, "steps": 20, "guidance": args.guidance}
            out, fraction = _flatten_with_extent("analytic" if name == "analytic" else "compact", r.x, "texture",
                                                 options)
            cells.append(at_extent_image(out, fraction, size) if args.at_tile_extent else _to_size(out, size))
        rows.append(np.concatenate(cells + [r.target["x0"]], axis=1))
    write_image(args.out, np.concatenate(rows, axis=0))
    print(f"{args.out}: {len(rows)} rows; columns crop | " + " | ".join(names) + " | x0")


def _log_mean(image: np.ndarray) -> np.ndarray:
    """Per-channel log of the mean linear colour: brightness errors in stops-like units (ln)."""
    return np.log(linear(image).reshape(-1, 3).mean(axis=0) + 1e-4)


def brightness(args) -> None:
    """How much of the flat target's mean colour the outputs get right, and how much of it the crop predicts.

    For each pair: e = log mean(x0) - log mean(output), per channel in linear light. Printed per method: the
    RMS of e over pairs and channels, its luminance part (mean, spread) and the spread of the rest (chroma).
    A small CNN is then trained on --train pairs to predict log mean(x0) - log mean(crop) from the crop
    alone (64², linear), and scored on the same test pairs: the part of the brightness gap a network can
    learn from these crops. Then where the gap comes from, with the true materials known: how much of
    ln(x0/albedo) and ln(crop/albedo) roughness, metallic, exposure jitter and albedo explain (least squares
    R²), per material source, and the pairs with the largest gaps."""
    from inference.synth.shards import iter_pairs
    names = ["identity", "analytic"] + [m for m in args.models.split(",") if m]
    errors = {n: [] for n in names}
    crops, gaps = [], []
    for i, r in enumerate(iter_pairs(args.data, limit=args.limit)):
        if i < args.skip:
            continue
        target = _log_mean(r.target["x0"])
        for name in names:
            if name == "identity":
                out = r.x
            else:
                from inference.evaluation.harness import _flatten_with_extent
                options = {} if name == "analytic" else {"checkpoint": name, "steps": args.steps, "guidance": 1.0}
                out, _ = _flatten_with_extent("analytic" if name == "analytic" else "compact", r.x, "texture",
                                              options)
            errors[name].append(target - _log_mean(out))
        crops.append(_small_linear(r.x))
        gaps.append(target - _log_mean(r.x))
    print(f"{len(gaps)} pairs of {args.data}; e = log mean(x0) - log mean(output), linear, per channel")
    for name, e in errors.items():
        e = np.array(e)
        print(f"  {name}: RMS e {np.sqrt((e ** 2).mean()):.3f}, luminance e mean {(e @ LUMINANCE).mean():+.3f} "
              f"sd {(e @ LUMINANCE).std():.3f}, chroma e sd {(e - (e @ LUMINANCE)[:, None]).std():.3f}")
    train_x, train_y = [], []
    for r in iter_pairs(args.train, limit=args.train_limit):
        train_x.append(_small_linear(r.x))
        train_y.append(_log_mean(r.target["x0"]) - _log_mean(r.x))
    net = _train_gap_regressor(np.stack(train_x), np.stack(train_y), args.epochs)
    with torch.no_grad():
        pred = net(torch.from_numpy(np.stack(crops))).numpy()
    gaps = np.stack(gaps)
    mean_gap = np.stack(train_y).mean(axis=0)
    for label, p in (("constant (train mean)", np.broadcast_to(mean_gap, gaps.shape)), ("CNN", pred)):
        e = gaps - p
        r2 = 1 - ((e @ LUMINANCE) ** 2).mean() / (((gaps - gaps.mean(0)) @ LUMINANCE) ** 2).mean()
        print(f"  crop x {label}: RMS e {np.sqrt((e ** 2).mean()):.3f}, luminance e sd {(e @ LUMINANCE).std():.3f}, "
              f"R² of luminance gap {r2:.2f}")
    _brightness_factors(args.data, args.factor_limit)


def _brightness_factors(data: str, limit: int) -> None:
    """Where the x0-crop brightness gap comes from, with each pair's true material maps at hand."""
    from inference.synth.shards import iter_pairs
    rows = []
    for r in iter_pairs(data, limit=limit):
        albedo = _log_mean(r.target["albedo"]) @ LUMINANCE
        x0, crop = _log_mean(r.target["x0"]) @ LUMINANCE, _log_mean(r.x) @ LUMINANCE
        rough, metal = float(r.target["roughness"].mean()), float(r.target["metallic"].mean())
        rows.append({"gap": x0 - crop, "x0/albedo": x0 - albedo, "crop/albedo": crop - albedo, "albedo": albedo,
                     "rough": rough, "metal": metal, "jitter": r.meta["exposure_jitter_stops"],
                     "source": r.meta["material_source"]})
    column = lambda k, rs=rows: np.array([r[k] for r in rs])
    print(f"{len(rows)} pairs of {data}: luminance gap ln mean(x0) - ln mean(crop) sd {column('gap').std():.3f}")
    for source in sorted({r["source"] for r in rows}):
        rs = [r for r in rows if r["source"] == source]
        print(f"  {source}: {len(rs)} pairs, gap sd {column('gap', rs).std():.3f}, x0/albedo sd "
              f"{column('x0/albedo', rs).std():.3f}, crop/albedo sd {column('crop/albedo', rs).std():.3f}, "
              f"roughness {column('rough', rs).mean():.2f} ± {column('rough', rs).std():.2f}")
    known = np.stack([np.ones(len(rows)), column("rough"), column("rough") ** 2, column("metal"), column("jitter"),
                      column("albedo")], axis=1)
    for name in ("gap", "x0/albedo", "crop/albedo"):
        y = column(name)
        residual = y - known @ np.linalg.lstsq(known, y, rcond=None)[0]
        r2 = 1 - residual.var() / y.var()
        print(f"  ln {name}: R² from roughness, roughness², metallic, jitter, albedo {r2:.2f} "
              f"(residual sd {residual.std():.3f})")
    for i in np.argsort(-np.abs(column("gap") - column("gap").mean()))[:6]:
        r = rows[i]
        print(f"    gap {r['gap']:+.2f}: x0/albedo {r['x0/albedo']:+.2f}, crop/albedo {r['crop/albedo']:+.2f}, "
              f"albedo ln {r['albedo']:.2f}, roughness {r['rough']:.2f}, {r['source']}")



def _small_linear(x: np.ndarray) -> np.ndarray:
    import cv2
    return np.ascontiguousarray(linear(cv2.resize(x, (64, 64), interpolation=cv2.INTER_AREA)).transpose(2, 0, 1))


def _train_gap_regressor(x: np.ndarray, y: np.ndarray, epochs: int):
    """Four strided convolutions, global mean and max pooling and the crop's log mean colour into a linear
    head: enough to see highlights."""
    from torch import nn

    class GapRegressor(nn.Module):
        def __init__(self):
            super().__init__()
            layers, c = [], 3
            for width in (32, 64, 96, 128):
                layers += [nn.Conv2d(c, width, 3, stride=2, padding=1), nn.GroupNorm(8, width), nn.SiLU()]
                c = width
            self.features = nn.Sequential(*layers)
            self.head = nn.Linear(2 * c + 3, 3)

        def forward(self, image):
            f = self.features(torch.log(image + 1e-3))
            stats = torch.log(image.mean(dim=(2, 3)) + 1e-3)
            return self.head(torch.cat([f.mean(dim=(2, 3)), f.amax(dim=(2, 3)), stats], dim=1))

    torch.manual_seed(0)
    net = GapRegressor()
    xs, ys = torch.from_numpy(x), torch.from_numpy(y.astype(np.float32))
    held = len(xs) // 10
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-4)
    for epoch in range(epochs):
        order = torch.randperm(len(xs) - held) + held
        for b in range(0, len(order), 64):
            idx = order[b:b + 64]
            loss = ((net(xs[idx]) - ys[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            val = float(((net(xs[:held]) - ys[:held]) ** 2).mean())
        print(f"    regressor epoch {epoch + 1}: train loss {float(loss.detach()):.4f}, held-out {val:.4f} "
              f"(constant {float(((ys[:held] - ys[held:].mean(0)) ** 2).mean()):.4f})")
    return net.eval()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("albedo-gain")
    p.add_argument("--train", required=True)
    p.add_argument("--test", required=True)
    p.add_argument("--train-limit", type=int, default=1200)
    p.add_argument("--limit", type=int, default=128)
    p = sub.add_parser("pbr")
    p.add_argument("--model", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--skip", type=int, default=0)
    p.add_argument("--limit", type=int, default=128)
    for name in ("texture", "per-step"):
        p = sub.add_parser(name)
        p.add_argument("--model", required=True)
        p.add_argument("--data", required=True)
        p.add_argument("--kind", default="texture", choices=("texture", "print"))
        p.add_argument("--skip", type=int, default=0)
        p.add_argument("--limit", type=int, default=6 if name == "texture" else 16)
    p = sub.add_parser("sheet")
    p.add_argument("--models", required=True, help="comma list of run or weights folders")
    p.add_argument("--data", required=True)
    p.add_argument("--skip", type=int, default=128)
    p.add_argument("--limit", type=int, default=134)
    p.add_argument("--guidance", type=float, default=1.0)
    p.add_argument("--at-tile-extent", action="store_true")
    p.add_argument("--out", required=True)
    p = sub.add_parser("brightness")
    p.add_argument("--models", default="", help="comma list of run or weights folders")
    p.add_argument("--train", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--skip", type=int, default=0)
    p.add_argument("--limit", type=int, default=128)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--train-limit", type=int, default=8000)
    p.add_argument("--epochs", type=int, default=12)
    p.add_argument("--factor-limit", type=int, default=256, help="pairs of --data for the factor study")
    args = parser.parse_args()
    torch.set_num_threads(2)
    {"albedo-gain": albedo_gain, "pbr": pbr, "texture": texture, "per-step": per_step,
     "sheet": sheet, "brightness": brightness}[args.what](args)


if __name__ == "__main__":
    main()
