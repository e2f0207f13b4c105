"""Reading what a run wrote."""
import h5py


def datasets(path):
    """Every dataset of the HDF5 file at ``path`` (by its path in the file) and the root's attributes."""
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        attrs = dict(f.attrs)
    return out, attrs
