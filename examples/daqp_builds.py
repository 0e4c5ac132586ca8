"""The real-time NMPC's compiled step on several builds of DAQP's C, in one process, in turn:
``ddmpc bench step``'s table once per shared library (``installed`` is the ``daqp`` extension
the venv has). docs/how-to/benchmarks.md quotes it ("DAQP built here").

    # DAQP 0.11.0's C sources from its sdist (pip download --no-binary daqp daqp==0.11.0), built twice
    cd daqp-0.11.0/csrc && for flags in "" "-march=native"; do
      gcc -O3 $flags -DPROFILING -fassociative-math -fno-signed-zeros -fno-trapping-math -fPIC -shared \\
          -Iinclude src/*.c -o /tmp/libdaqp${flags:+-native}.so -lm; done
    python examples/daqp_builds.py installed /tmp/libdaqp.so /tmp/libdaqp-native.so

Each library must be the installed DAQP version (its structs are those the compiled step mirrors).
Two rounds over the libraries, so that the machine's drift shows as a difference between rounds."""

import sys

from ddmpc.bench.step import bench_step
from ddmpc.control.compiled_step import compiled_step_unavailable, use_daqp_library


def main(libraries: list[str]) -> None:
    import daqp

    reason = compiled_step_unavailable()
    if reason:
        sys.exit(f"daqp_builds: {reason}")
    for round_ in (1, 2):
        for lib in libraries:
            use_daqp_library(daqp.__file__ if lib == "installed" else lib)
            print(f"\n## round {round_}: {lib}", flush=True)
            bench_step(horizons=(20, 40), steps=300)


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
