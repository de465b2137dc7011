"""DATAIO reference: OpenSim 4.6 reads .mot/.sto files (legacy Storage and TimeSeriesTable)."""
import numpy as np
import opensim as osim
from refio import load_inputs, save_outputs

inp = load_inputs()
out = {}
for k, path in enumerate(inp["files"]):
    sto = osim.Storage(path)
    labels = sto.getColumnLabels()
    labels = [labels.get(i) for i in range(labels.getSize())][1:]  # without "time"
    arr = osim.ArrayDouble()
    sto.getTimeColumn(arr)
    out[f"s{k}_time"] = np.array([arr.get(i) for i in range(arr.getSize())])
    cols = []
    for j in range(len(labels)):
        col = osim.ArrayDouble()
        sto.getDataColumn(j, col)
        cols.append([col.get(i) for i in range(col.getSize())])
    out[f"s{k}_data"] = np.array(cols).T.reshape(sto.getSize(), len(labels))
    out[f"s{k}_labels"] = labels
    out[f"s{k}_deg"] = bool(sto.isInDegrees())
    out[f"s{k}_name"] = sto.getName()
    try:
        t = osim.TimeSeriesTable(path)
        out[f"t{k}_time"] = np.array(t.getIndependentColumn())
        out[f"t{k}_data"] = t.getMatrix().to_numpy().reshape(t.getNumRows(), t.getNumColumns())
        out[f"t{k}_labels"] = list(t.getColumnLabels())
        out[f"t{k}_deg"] = t.getTableMetaDataAsString("inDegrees")
        out[f"t{k}_error"] = ""
    except Exception as e:  # report instead of failing: the test decides
        out[f"t{k}_error"] = str(e)
save_outputs(**out)

# OpenSim's own writers, for our reader: STOFileAdapter (TimeSeriesTable) and Storage.print
if "write_dir" in inp:
    import os
    t, y, labels = inp["w_time"], inp["w_data"], inp["w_labels"]
    table = osim.TimeSeriesTable()
    table.setColumnLabels(labels)
    for i in range(len(t)):
        table.appendRow(float(t[i]), osim.RowVector(list(map(float, y[i]))))
    table.addTableMetaDataString("inDegrees", "yes")
    osim.STOFileAdapter.write(table, os.path.join(inp["write_dir"], "osim_table.sto"))
    sto = osim.Storage()
    sto.setName("from Storage.print")
    lab = osim.ArrayStr()
    for s in ["time"] + list(labels):
        lab.append(s)
    sto.setColumnLabels(lab)
    for i in range(len(t)):
        sto.append(float(t[i]), osim.Vector(list(map(float, y[i]))))
    sto.setInDegrees(False)
    sto.printResult(sto, "osim_storage", inp["write_dir"], -1, ".mot")
