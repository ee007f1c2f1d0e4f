"""Write the packaged ``models/scene.xml``: the MJCF rig of a scenario (default ``mujoco``).

    python scripts/write_scene.py [--scenario NAME_OR_FILE] [--smoke]

tests/test_models.py fails when the packaged file is stale. ``--smoke`` builds the text and
compiles it without writing (what the test suite runs).
"""

from __future__ import annotations

import argparse
from importlib import resources

import mujoco

from bench.scenarios import load
from models.hexapod import SCENE_FILE, hexapod_xml


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="mujoco")
    parser.add_argument("--smoke", action="store_true", help="compile only, write nothing")
    args = parser.parse_args(argv)
    text = hexapod_xml(load(args.scenario))
    if args.smoke:
        mujoco.MjModel.from_xml_string(text)
        print(f"{len(text)} characters of MJCF compile")
        return 0
    target = resources.files("models").joinpath(SCENE_FILE)
    with resources.as_file(target) as path:
        path.write_text(text)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
