"""DATAIO reference: OpenSim 4.6 reads .trc files (TRCFileAdapter and MarkerData)."""
import numpy as np
import opensim as osim
from refio import load_inputs, save_outputs

inp = load_inputs()
out = {}
for k, path in enumerate(inp["files"]):
    t = osim.TimeSeriesTableVec3(path)
    flat = t.flatten()
    n, m = t.getNumRows(), t.getNumColumns()
    out[f"m{k}_time"] = np.array(t.getIndependentColumn())
    out[f"m{k}_xyz"] = flat.getMatrix().to_numpy().reshape(n, m, 3)
    out[f"m{k}_names"] = list(t.getColumnLabels())
    out[f"m{k}_units"] = t.getTableMetaDataAsString("Units")
    out[f"m{k}_rate"] = float(t.getTableMetaDataAsString("DataRate"))
    md = osim.MarkerData(path)
    out[f"d{k}_nframes"] = md.getNumFrames()
    out[f"d{k}_units"] = md.getUnits().getAbbreviation()
    names = md.getMarkerNames()
    out[f"d{k}_names"] = [names.get(i) for i in range(names.getSize())]
    last = md.getFrame(md.getNumFrames() - 1)
    out[f"d{k}_last"] = np.array([[last.getMarker(j)[i] for i in range(3)]
                                  for j in range(md.getNumMarkers())])
    out[f"d{k}_time"] = np.array([md.getFrame(i).getFrameTime() for i in range(md.getNumFrames())])
save_outputs(**out)
