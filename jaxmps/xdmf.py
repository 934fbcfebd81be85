"""run.xdmf: what ParaView opens. Views of the frames in run.h5 (HDF5 virtual datasets, no data
copied; 2D vectors padded to 3D) and the XDMF text that names them."""
from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np


# what run.xdmf calls each array, its HDF5 source, number type and unit
_XDMF_ARRAYS = (("velocity", "Vector", "Float", 4, "m/s"), ("pressure", "Scalar", "Float", 4, "Pa"),
                ("surface", "Scalar", "Char", 1, "1 free surface, 0 not"))


def frame_views(f, k):
    """Views of frame k for ParaView, /xdmf/frames/<k>/{position, velocity, pressure, surface}:
    HDF5 virtual datasets mapping /frames/<name>[k] (no data copied), with 2D vectors padded to
    three components by the fill value 0. Both of ParaView's XDMF readers read plain datasets,
    where its Xdmf3 reader cannot read hyperslabs of the (F, N, D) frame arrays."""
    g = f.require_group(f"xdmf/frames/{k}")
    for name in ("position", "velocity", "pressure", "surface"):
        if name in g:
            continue
        src = f["frames/" + name]
        shape = (src.shape[1], 3) if src.ndim == 3 else (src.shape[1],)
        layout = h5py.VirtualLayout(shape=shape, dtype=src.dtype)
        source = h5py.VirtualSource(".", src.name, shape=src.shape)[k]
        if src.ndim == 3:
            layout[:, :src.shape[2]] = source
        else:
            layout[:] = source
        g.create_virtual_dataset(name, layout, fillvalue=0)


def _item(h5name, path, dims, number_type="Float", precision=4):
    return (f'<DataItem Dimensions="{dims}" NumberType="{number_type}" Precision="{precision}" '
            f'Format="HDF">{h5name}:{path}</DataItem>')


def write_xdmf(f, xdmf_path):
    """An XDMF index of the frames in `f`: a temporal collection of one grid of N vertices per
    frame, its geometry XYZ (z = 0 in 2D), its arrays the frame views of `frame_views` (made here
    for frames that have none yet, so a file from before the views gets them too), each with
    an explicit number type, precision and unit; `f` is flushed first. Read by both ParaView readers, the Xdmf3 one that
    File > Open picks and the older XDMF one (tests/test_cli.py)."""
    xdmf_path = Path(xdmf_path)
    h5name = Path(f.filename).name
    times = f["frames/time"][:]
    n = f["kind"].shape[0]
    if "xdmf/vertex" not in f:
        f.create_dataset("xdmf/vertex", data=np.arange(n, dtype=np.int32))
    topology = (f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1">'
                f'{_item(h5name, "/xdmf/vertex", n, "Int")}</Topology>')
    kind = (f'<Attribute Name="kind" AttributeType="Scalar" Center="Node">'
            f'<Information Name="units" Value="0 fluid, 1 wall, 2 ghost"/>{_item(h5name, "/kind", n, "Char", 1)}'
            f'</Attribute>')
    for k in range(len(times)):
        frame_views(f, k)
    f.flush()  # the data and views on disk before the index that names them
    grids = []
    for k in range(len(times)):
        base = f"/xdmf/frames/{k}"
        arrays = "".join(
            f'<Attribute Name="{name}" AttributeType="{kind_}" Center="Node"><Information Name="units" Value="{unit}"/>'
            f'{_item(h5name, f"{base}/{name}", f"{n} 3" if kind_ == "Vector" else n, number_type, precision)}'
            f'</Attribute>'
            for name, kind_, number_type, precision, unit in _XDMF_ARRAYS)
        grids.append(
            f'<Grid Name="frame {k}" GridType="Uniform"><Time Value="{float(times[k])!r}"/>{topology}'
            f'<Geometry GeometryType="XYZ"><Information Name="units" Value="m"/>'
            f'{_item(h5name, f"{base}/position", f"{n} 3")}</Geometry>{arrays}{kind}</Grid>')
    text = ('<?xml version="1.0" ?>\n<Xdmf Version="3.0">\n<Domain>\n'
            '<Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
            + "\n".join(grids) + "\n</Grid>\n</Domain>\n</Xdmf>\n")
    tmp = xdmf_path.with_name(xdmf_path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, xdmf_path)  # atomic: a reader never sees half a file
