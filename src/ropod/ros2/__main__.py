"""``python -m ropod.ros2 [--config FILE] [--base sim|loopback] [--ros-args ...]``: the node (ropod.ros2.node)."""

import argparse
import sys
from pathlib import Path


def _main(argv: list[str]) -> int:
    own, ros_args = (argv[:argv.index("--ros-args")], argv[argv.index("--ros-args"):]) if "--ros-args" in argv \
        else (argv, [])
    parser = argparse.ArgumentParser(prog="python -m ropod.ros2", description="The compliant base as a ROS 2 "
                                     "lifecycle node (arguments after --ros-args go to ROS).")
    parser.add_argument("--config", type=Path, help="ROS 2 parameter file (/**: ros__parameters:) or a ropod "
                        "TOML/YAML config")
    parser.add_argument("--base", default="sim", choices=("sim", "loopback"),
                        help="the simulated base in the runtime process (sim) or in a second one over UDP")
    args = parser.parse_args(own)
    from ..params import ParameterError
    try:
        from .node import main
    except ImportError as err:
        print(f"ropod ros2 needs ROS 2's Python packages: pip install 'ropod[ros]' ({err})", file=sys.stderr)
        return 2
    try:
        return main(args.config, args.base, ros_args)
    except ParameterError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
