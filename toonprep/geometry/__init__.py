"""Pure numpy kernels on arrays: no file formats, no glTF."""
