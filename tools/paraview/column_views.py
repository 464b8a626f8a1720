#!/usr/bin/env pvpython
"""Renders examples/column_collapse's ParaView series offscreen: the column's surface, seen from
the free front corner, coloured by speed or by equivalent plastic strain, at chosen times, with
the initial 4 m x 0.5 m x 2 m outline; the views go side by side into one PNG. Optionally saves
the pipeline as a ParaView state file to open the series interactively.

    pvpython --force-offscreen-rendering tools/paraview/column_views.py \\
        OUT.png DIR velocity|plastic T [T ...] [--state OUT.pvsm]

DIR is the run's --out directory (it holds column.pvd); T are times in seconds (the series'
nearest output time is shown). The colour range is fixed over the times shown (0 to the largest
value among them), so the panels compare. Needs ParaView's pvpython (Debian: paraview) and
matplotlib (python3-matplotlib) for the montage.
"""
import os
import sys
import tempfile

from paraview.simple import (Box, ColorBy, CreateView, GetColorTransferFunction,
                             GetScalarBar, PVDReader, Render, SaveScreenshot, SaveState, Show)

FIELDS = {
    "velocity": ("velocity [m/s]", "Magnitude", "speed [m/s]", "Turbo"),
    "plastic": ("equivalent plastic strain [-]", None, "equivalent plastic strain [-]", "Viridis (matplotlib)"),
}
SIZE = [1000, 560]


def field_range(reader, array, component, times):
    """0 and the largest value of the field over `times` (magnitude for a vector)."""
    top = 0.0
    for t in times:
        reader.UpdatePipeline(t)
        info = reader.PointData[array]
        top = max(top, info.GetRange(-1 if component == "Magnitude" else 0)[1])
    return 0.0, max(top, 1e-12)


def nearest(times, t):
    return min(times, key=lambda s: abs(s - t))


def main(argv):
    state = None
    if "--state" in argv:
        k = argv.index("--state")
        state = argv[k + 1]
        argv = argv[:k] + argv[k + 2:]
    if len(argv) < 5 or argv[3] not in FIELDS:
        raise SystemExit(__doc__)
    out, directory, field = argv[1], argv[2], argv[3]
    array, component, label, preset = FIELDS[field]
    pvd = os.path.abspath(os.path.join(directory, "column.pvd"))
    reader = PVDReader(FileName=pvd)
    reader.UpdatePipelineInformation()
    series = list(reader.TimestepValues)
    times = [nearest(series, float(t)) for t in argv[4:]]

    view = CreateView("RenderView")
    view.ViewSize = SIZE
    view.OrientationAxesVisibility = 0
    view.UseColorPaletteForBackground = 0
    view.Background = [1.0, 1.0, 1.0]
    display = Show(reader, view)
    display.Representation = "Surface"
    ColorBy(display, ("POINTS", array, component) if component else ("POINTS", array))
    lut = GetColorTransferFunction(array)
    lut.ApplyPreset(preset, True)
    lo, hi = field_range(reader, array, component, times)
    lut.RescaleTransferFunction(lo, hi)
    lut.AutomaticRescaleRangeMode = "Never"
    display.SetScalarBarVisibility(view, True)
    bar = GetScalarBar(lut, view)
    bar.Title = label
    bar.ComponentTitle = ""
    bar.TitleColor = bar.LabelColor = [0.1, 0.1, 0.1]
    bar.WindowLocation = "Any Location"
    bar.Orientation = "Horizontal"
    bar.Position = [0.3, 0.04]
    bar.ScalarBarLength = 0.4
    bar.RangeLabelFormat = "%.3g"

    outline = Box(XLength=4.0, YLength=0.5, ZLength=2.0, Center=[2.0, 0.25, 1.0])
    outline_display = Show(outline, view)
    outline_display.Representation = "Wireframe"
    outline_display.AmbientColor = outline_display.DiffuseColor = [0.45, 0.45, 0.45]
    outline_display.ColorArrayName = ["POINTS", ""]

    # From the free front (x = 4 m, y = 0) and above: the run-out, the face and the top. Set
    # after a first render, since paraview.simple's first Render() resets the camera to fit.
    Render(view)
    view.CameraPosition = [6.3, -4.6, 3.5]
    view.CameraFocalPoint = [2.5, 0.25, 0.8]
    view.CameraViewUp = [0.0, 0.0, 1.0]
    view.CameraViewAngle = 30

    if state:
        view.ViewTime = times[-1]
        SaveState(state)
        # The state names the series relative to the working directory of whoever opens it
        # (ParaView: File > Load State, "Search files under specified directory" to move it).
        with open(state) as f:
            text = f.read()
        with open(state, "w") as f:
            f.write(text.replace(pvd, os.path.join(os.path.basename(os.path.normpath(directory)),
                                                   "column.pvd")))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    with tempfile.TemporaryDirectory() as tmp:
        images = []
        for k, t in enumerate(times):
            view.ViewTime = t
            Render(view)
            path = os.path.join(tmp, "view_%d.png" % k)
            SaveScreenshot(path, view, ImageResolution=SIZE)
            images.append(mpimg.imread(path))
        cols = 2 if len(images) > 1 else 1
        rows = (len(images) + cols - 1) // cols
        fig, axes = plt.subplots(rows, cols, figsize=(5.0 * cols, 2.9 * rows), squeeze=False)
        for ax in axes.flat:
            ax.axis("off")
        for ax, img, t in zip(axes.flat, images, times):
            ax.imshow(img)
            ax.set_title("t = %.2f s" % t, fontsize=10)
        fig.subplots_adjust(left=0.01, right=0.99, top=0.94, bottom=0.01, wspace=0.02, hspace=0.1)
        fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(sys.argv)
