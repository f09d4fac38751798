"""compare: reads result files (through cases.results) and never imports a solver or
starts a run (the command line, granbench/cli/, runs targets and then calls compare).

    signals     force per unit width, alignment, resampling, zero-phase low-pass,
                peak, arrival, static plateau, impulse, normalised error
    kinematics  points binned along x: free surface h(x, t), front, impact state, Froude
    deadzone    the slow region in front of the wall: length, height, area over time
    formulas    hydrostatic / hydrodynamic design formulas with their coefficients
    references  measured maxima with provenance (compare/data/chute_measurements.json)
    metrics     tidy tables of metrics for any set of result files; DEM-vs-MPM discrepancy
    report      HTML (self-contained) + Markdown reports and the index page
    xdmf        XDMF beside a result file for ParaView (granbench export)
    synthetic   synthetic result files with known answers (tests, development)
"""
