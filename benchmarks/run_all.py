"""Run every benchmark in this folder, one after the other (each writes benchmarks/results/*.json).

    python benchmarks/run_all.py            # or: make bench
    python benchmarks/run_all.py --quick    # the quick variants where a script has one
"""
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

if __name__ == "__main__":
    extra = sys.argv[1:]
    failed = []
    for script in sorted(HERE.glob("bench_*.py")):
        print(f"\n=== {script.name}", flush=True)
        if subprocess.run([sys.executable, str(script), *extra]).returncode != 0:
            failed.append(script.name)
    if failed:
        sys.exit(f"failed: {', '.join(failed)}")
