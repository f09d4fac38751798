"""compare: reads result files (through cases.results) and never imports a solver or
starts a run (the command line, granbench/cli/, runs targets and then calls compare).

    signals     force per unit width, alignment, resampling, zero-phase low-pass,
                peak, arrival, static plateau, impulse, normalised error
    kinematics  points binned along x: free surface h(x, t), front, impact state, Froude
    deadzone    the slow region in front of the wall: length, height, area over time
    formulas    hydrostatic / hydrodynamic design formulas with their coefficients
    references  measured maxima with provenance (compare/data/chute_measurements.json)
    metrics     tidy tables of metrics for any set of result files; DEM-vs-MPM discrepancy
    report      a chute case's report and the index page; with report_model (CaseReport,
                SolverEntry), report_figures (fig_*), report_tables (the tables),
                figure_output (PNG/SVG at DPI, font and layout checks)
    page        the page model and the one renderer: Markdown, rendered to the HTML
    families    per case family: analysis, settings, report, baseline measures
    report_bodies  a bodies case's report; bodies_analysis, bodies_figures, bodies_tables;
                bodies (torque, repose, Lacey), bounces (sphere pairs)
    paper_figures  the founding paper's Figs 2-6 (paper_common, paper_measures,
                paper_sample_figures, paper_impact_figures)
    column_family  the column-collapse family (column_measures, column_report)
    calibration the μ(I) calibration from DEM inclined flows
    baseline    regression baselines
    xdmf        XDMF beside a result file for ParaView (granbench export)
    synthetic   synthetic result files with known answers (tests, development)
"""
