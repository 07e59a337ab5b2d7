"""Input and output: VTU/PVTU for ParaView, atomic files, the JSON summary, plots."""
