"""How the paper's figures are numbered, coloured and written (no plotting library here)."""

#: Output formats `pendulum3d_ros.analysis.figures.plot_bags` writes.
FORMATS = ('png', 'pdf', 'svg')
DPI = 150
#: First figure number of each scenario (upright: Fig. 2-5, tracking: Fig. 6-9).
FIRST_FIGURE = {'tracking': 6}
#: Each law's colour, the same in every figure; the colours of other runs, in order.
CONTROLLER_COLOURS = {'gptsmc': 'C0', 'gsmc': 'C1', 'gfntsmc': 'C2'}
OTHER_COLOURS = ('C3', 'C4', 'C5', 'C6', 'C8', 'C9', 'C7')
