"""Config overrides tests share."""

#: The generalization stage with no adaptation study and its calibration study at its smallest,
#: for tests that run the stage for something else. The minimum it derives stays 10, the
#: default, so what those tests expect of a registered model's calibration is unchanged, and the
#: registered model is the GCN champion's (the only candidate across families).
SMALL_GENERALIZATION = [
    "pipeline.generalization.adaptation.families=[]",
    "pipeline.generalization.calibration_study.sizes=[10,all]",
    "pipeline.generalization.calibration_study.draws=1",
    "pipeline.generalization.calibration_study.mix_size=20",
    "pipeline.generalization.calibration_study.mix_fractions=[0.5]",
    "pipeline.generalization.calibration_study.tolerance=1.0",
    "pipeline.generalization.calibration_study.classical.trees=5",
    # the champion across families: the GCN alone (its fold-models the calibration study's)
    "pipeline.generalization.champion.members=[{name:gcn,family:gcn}]",
    "pipeline.generalization.champion.ensembles=[]",
]
