"""Benchmark results as JSON under bench/results/, written whole or not at all."""
import json
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def save_json(name, data):
    """Write bench/results/<name>.json; returns its path relative to the repository."""
    folder = os.path.join(ROOT, "bench", "results")
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, f"{name}.json")
    with open(path + ".tmp", "w") as f:
        json.dump(data, f, indent=1)
    os.replace(path + ".tmp", path)
    return os.path.relpath(path, ROOT)
