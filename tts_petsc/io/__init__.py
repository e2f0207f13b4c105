"""Output files: the HDF5 result, the XDMF index of the tether mesh for ParaView, checkpoints."""
