"""The lift experiment's stages, one module each, in the order ``run_lift`` calls them:

teacher -> holding -> plans -> histories -> policy -> nuts -> evaluation -> comparison -> probe
-> robustness -> calibration -> baselines

Each stage is a function of exactly the settings and results it needs (keyword arguments or a
small frozen settings class of its own) and returns a frozen result
(``npimitate.experiment.stage_results``) or a result of the machinery it runs. No stage reads the
run's ``LiftExperimentConfig``, writes a file or imports another stage;
``npimitate.experiment.lift_result.run_lift`` joins them and
``npimitate.experiment.lift_report.lift_report`` builds ``report.json`` from what they return.
"""
