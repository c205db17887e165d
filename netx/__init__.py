"""ANN -> SDNN conversion, netx HDF5 export, and a bit-exact batched emulator of netx's fixed-point models."""
