"""Run OpenSim 4.6's InverseDynamicsTool on given files (reference for swimopt id).

Inputs (JSON): model, coordinates, external_loads (or ""), t0, t1, lowpass (Hz, negative:
none), exclude (list of forces_to_exclude entries, e.g. ["Muscles"]), repeats (int, how
many times the tool is run for timing; default 1).

The setup file is written into the I/O folder (the shipped Gait2392 setup names a model
that is not beside it) with absolute paths, as ``id_setup.xml``; its path is returned so
that swimopt can read the very same setup.

Outputs: time (n,), data (n, m), labels (list of m str, the .sto column labels without
time), setup (path), wall_time_s (best of ``repeats`` runs of ``tool.run()``, the model
loading included since the tool loads the model itself), header (the .sto header lines).
"""
import time
from pathlib import Path

import numpy as np
import opensim as osim
from refio import _DIR, load_inputs, save_outputs

inp = load_inputs()
out_dir = Path(_DIR) / "results"
out_dir.mkdir(exist_ok=True)
setup = Path(_DIR) / "id_setup.xml"
loads = inp.get("external_loads") or ""
setup.write_text(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
    <InverseDynamicsTool name="swimopt_reference">
        <results_directory>{out_dir}</results_directory>
        <model_file>{inp['model']}</model_file>
        <time_range>{inp['t0']!r} {inp['t1']!r}</time_range>
        <forces_to_exclude>{' '.join(inp.get('exclude', []))}</forces_to_exclude>
        <external_loads_file>{loads}</external_loads_file>
        <coordinates_file>{inp['coordinates']}</coordinates_file>
        <lowpass_cutoff_frequency_for_coordinates>{float(inp['lowpass'])!r}
        </lowpass_cutoff_frequency_for_coordinates>
        <output_gen_force_file>id_opensim.sto</output_gen_force_file>
    </InverseDynamicsTool>
</OpenSimDocument>
""")

best = float("inf")
for _ in range(int(inp.get("repeats", 1))):
    tool = osim.InverseDynamicsTool(str(setup))
    t = time.perf_counter()
    ok = tool.run()
    best = min(best, time.perf_counter() - t)
    if not ok:
        raise SystemExit("InverseDynamicsTool.run() returned false")

sto = out_dir / "id_opensim.sto"
lines = sto.read_text().splitlines()
end = next(i for i, s in enumerate(lines) if s.strip() == "endheader")
labels = lines[end + 1].split("\t")
assert labels[0] == "time", labels[:3]
rows = [[float(v) for v in s.split()] for s in lines[end + 2:] if s.strip()]
arr = np.array(rows)
save_outputs(time=arr[:, 0], data=arr[:, 1:], labels=labels[1:], setup=str(setup),
             wall_time_s=best, header=lines[:end + 1])
