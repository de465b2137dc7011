"""Smoke reference: OpenSim loads a model and reports its sizes."""
import opensim as osim
from refio import load_inputs, save_outputs

inp = load_inputs()
m = osim.Model(inp["model"])
m.initSystem()
save_outputs(n_coordinates=m.getNumCoordinates(), n_muscles=m.getMuscles().getSize(),
             version=osim.GetVersionAndDate())
