"""The fixed suites of randomised synthetic recordings: ``dev`` to tune on, ``test`` to decide on.

    .venv/bin/python benchmarks/suites.py --write            # the manifests from the seeds
    .venv/bin/python benchmarks/suites.py --make dev [--out DIR] [--verify] [--only NAMES]

Each suite is a list of ``jaxhand.synth.world.World`` seeds (dev and test disjoint) whose drawn
factors are committed in ``benchmarks/suites/SUITE.json``, so every run measures the same
recordings, and a change to ``World.draw`` that would change them shows in the manifest's diff.
``--make`` synthesises a suite's recordings under ``DIR/recordings/SUITE/`` (kept; made once)
and writes each recording's content hash; ``--verify`` compares those with the manifest's, so a
suite regenerates bit-identically or says which recording does not. Tune on ``dev`` only; a
rule stays only if it does not cost on ``test`` pooled.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
MANIFESTS = ROOT / "benchmarks" / "suites"
SEEDS = {"dev": range(1000, 1012), "test": range(2000, 2030), "dev2": range(3000, 3050)}
"""World seeds of each suite: 12 to tune on, 30 held out, and 50 more to tune on, made and run
in chunks (``--only``) for the motions ``dev`` draws none of (precision grasp, reach)."""
FACTORS = ("motion", "camera", "resolution", "sensor", "fps", "table", "sleeve", "surface",
           "hand_length", "palm_thickness", "elevation", "distance", "speed", "other_hand",
           "face_near")  # fmt: skip
"""The factors the breakdown groups by (continuous ones in bins: ``factor_value``)."""


def manifest(suite: str) -> dict:
    """The committed manifest of ``suite`` (``--write`` makes it)."""
    path = MANIFESTS / f"{suite}.json"
    if not path.exists():
        raise SystemExit(f"{path}: no manifest; run benchmarks/suites.py --write")
    return json.loads(path.read_text())


def worlds(suite: str):
    """The suite's worlds, from its manifest; each checked against ``World.draw`` of its seed."""
    from jaxhand.synth.world import World

    out = []
    for entry in manifest(suite)["recordings"]:
        world = World.from_dict(entry["world"])
        if not world.matches(World.draw(world.seed)):
            raise SystemExit(
                f"{suite} seed {world.seed}: World.draw no longer gives the "
                "manifest's factors; rewrite the manifest (--write) on purpose"
            )
        out.append(world)
    return out


def selected(suite: str, only: str | None):
    """The suite's worlds, or those of them named (or seeded) in the comma-separated ``only``."""
    keep = {x for x in (only or "").split(",") if x}
    return [w for w in worlds(suite) if not keep or name(w) in keep or str(w.seed) in keep]


def name(world) -> str:
    return f"w{world.seed}_{world.motion}"


def content_hash(folder: Path) -> str:
    """SHA-256 over a recording folder's file names and bytes (sorted)."""
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(folder)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def recording(out: Path, suite: str, world) -> Path:
    """The suite recording of ``world`` under ``out/recordings/SUITE``, made the first time."""
    from jaxhand.synth.world import make_world_recording

    rec = out / "recordings" / suite / name(world)
    if not (rec / "groundtruth" / "meta.json").exists():
        print(f"synthesising {rec} ({world.frames} frames)", flush=True)
        make_world_recording(world, rec, overwrite=True)
    return rec


def factor_value(world, factor: str):
    """The value a breakdown groups ``world`` by for ``factor`` (bins for continuous ones)."""
    if factor == "surface":
        return world.hand["surface"]
    if factor == "hand_length":
        mm = world.hand["hand_length_mm"]
        return "small (<175)" if mm < 175 else "large (>195)" if mm > 195 else "medium"
    if factor == "palm_thickness":
        mm = world.hand["palm_thickness_mm"]
        return "thin (<25)" if mm < 25 else "thick (>30)" if mm > 30 else "medium"
    if factor == "elevation":
        return f"{int(world.elevation_deg // 25) * 25}-{int(world.elevation_deg // 25) * 25 + 25}°"
    if factor == "distance":
        lo = int(world.distance_mm // 300) * 300
        return f"{lo}-{lo + 300} mm"
    if factor == "speed":
        return "slow (<0.8)" if world.speed < 0.8 else "fast (>1.25)" if world.speed > 1.25 \
            else "normal"  # fmt: skip
    return getattr(world, factor)


def write_manifests(only_new: bool = False) -> None:
    """Each suite's manifest from its seeds (``only_new``: only those not written yet, since a
    float's last digit can differ between machines and would drop a stored hash)."""
    from jaxhand.synth.world import World

    MANIFESTS.mkdir(parents=True, exist_ok=True)
    for suite, seeds in SEEDS.items():
        path = MANIFESTS / f"{suite}.json"
        if only_new and path.exists():
            continue
        old = json.loads(path.read_text()) if path.exists() else {"recordings": []}
        hashes = {e["world"]["seed"]: e.get("sha256") for e in old["recordings"]}
        recs = []
        for s in seeds:
            w = World.draw(s)
            entry = {"name": name(w), "frames": w.frames, "world": w.to_dict()}
            if hashes.get(s) and old_world(old, s) == w.to_dict():
                entry["sha256"] = hashes[s]
            recs.append(entry)
        doc = {"suite": suite, "seeds": [seeds.start, seeds.stop - 1],
               "frames": sum(e["frames"] for e in recs), "recordings": recs}  # fmt: skip
        path.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {path}: {len(recs)} recordings, {doc['frames']} frames")


def old_world(doc: dict, seed: int):
    return next((e["world"] for e in doc["recordings"] if e["world"]["seed"] == seed), None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--write", action="store_true", help="write the manifests from the seeds")
    ap.add_argument("--write-new", action="store_true", help="write the suites without one")
    ap.add_argument("--make", choices=tuple(SEEDS), help="synthesise a suite's recordings")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    ap.add_argument("--verify", action="store_true", help="compare hashes with the manifest")
    ap.add_argument("--only", default=None, help="with --make: these names or seeds")
    ap.add_argument("--record-hashes", action="store_true",
                    help="store the made recordings' hashes in the manifest")  # fmt: skip
    args = ap.parse_args(argv)
    if args.write or args.write_new:
        write_manifests(only_new=args.write_new)
    if args.make:
        doc, bad = manifest(args.make), []
        keep = {name(w) for w in selected(args.make, args.only)}
        for entry, world in zip(doc["recordings"], worlds(args.make), strict=True):
            if name(world) not in keep:
                continue
            t0 = time.perf_counter()
            digest = content_hash(recording(args.out, args.make, world))
            if args.record_hashes:
                entry["sha256"] = digest
            if args.verify and entry.get("sha256") not in (None, digest):
                bad.append(entry["name"])
            print(f"{entry['name']}: {digest[:12]} ({time.perf_counter() - t0:.0f} s)")
        if args.record_hashes:
            (MANIFESTS / f"{args.make}.json").write_text(json.dumps(doc, indent=1) + "\n")
        if args.verify:
            missing = [e["name"] for e in doc["recordings"] if e["name"] in keep
                       and not e.get("sha256")]  # fmt: skip
            print(f"verify: {len(keep) - len(bad) - len(missing)} identical, "
                  f"{len(bad)} differ {bad}, {len(missing)} without a stored hash")  # fmt: skip
            return 1 if bad else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
