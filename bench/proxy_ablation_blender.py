"""Blender side of bench/proxy_ablation.py: one proxy with one degradation component patched.

    blender -b --factory-startup --python-exit-code 1 --python bench/proxy_ablation_blender.py -- \
        --patch '{"crown": "hull"}' [--rng-salt K] --only-proxy --from-scene samples/courtyard \
        --degradation 2 --out DIR

Imports samples/generate/make_scene.py as a module, replaces entries of degrade.LEVELS[level] (the
level given by --degradation) in this Blender process only, then runs make_scene's own main() on the
remaining arguments: the proxy goes through the same path as `make_scene.py --only-proxy` (layout
from --from-scene, build_proxy, write_ply). The rng stays seeded by (seed, level), so a patched L2
draws from L2's stream; a patch that changes the hole count or the vertex count changes which noise
each vertex gets (a different draw of the same distribution). --rng-salt K seeds the damage rng with
(seed, level, K) instead: the same level with other holes and another noise draw, the control that
says how much of a variant's change a mere re-draw gives. Nothing on disk in samples/ changes.
"""
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "samples", "generate"))
import make_scene  # noqa: E402  (imports degrade from the same folder)


def take(argv, flag):
    """(value of `flag`, argv without it); value None when absent."""
    if flag not in argv:
        return None, argv
    i = argv.index(flag)
    if i + 1 >= len(argv):
        raise SystemExit(f"proxy_ablation_blender: {flag} needs a value")
    return argv[i + 1], argv[:i] + argv[i + 2:]


def main(argv):
    salt, argv = take(argv, "--rng-salt")
    if salt is not None:
        try:
            salt = int(salt)
        except ValueError:
            raise SystemExit(f"proxy_ablation_blender: --rng-salt {salt!r} is not an integer")
        np = make_scene.degrade.np
        default_rng = np.random.default_rng
        # degrade.build_proxy's one generator, default_rng([seed, level]), becomes [seed, level, salt]
        make_scene.degrade.np = type(sys)("np_salted")
        make_scene.degrade.np.__dict__.update(np.__dict__)
        make_scene.degrade.np.random = type(sys)("random_salted")
        make_scene.degrade.np.random.__dict__.update(np.random.__dict__)
        make_scene.degrade.np.random.default_rng = lambda s: default_rng(list(s) + [salt])
    if "--patch" not in argv or argv.index("--patch") + 1 >= len(argv):
        raise SystemExit("proxy_ablation_blender: --patch JSON is required (e.g. '{\"crown\": \"hull\"}')")
    i = argv.index("--patch")
    try:
        patch = json.loads(argv[i + 1])
    except ValueError as e:
        raise SystemExit(f"proxy_ablation_blender: --patch {argv[i + 1]!r} is not JSON: {e}")
    rest = argv[:i] + argv[i + 2:]
    level = make_scene.parse_args(rest).degradation
    levels = make_scene.degrade.LEVELS
    if patch and level not in levels:
        raise SystemExit(f"proxy_ablation_blender: level {level} has no degradation parameters to patch")
    if not isinstance(patch, dict):
        raise SystemExit("proxy_ablation_blender: --patch must be a JSON object")
    unknown = sorted(set(patch) - set(levels[level])) if patch else []
    if unknown:
        raise SystemExit(f"proxy_ablation_blender: unknown component(s) {unknown}; known: {sorted(levels[level])}")
    for k, v in patch.items():
        levels[level][k] = tuple(v) if isinstance(v, list) else v
    print(f"proxy_ablation_blender: level {level} = {levels.get(level, 'exact geometry')}, rng salt {salt}",
          file=sys.stderr, flush=True)
    make_scene.main(rest)


main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
