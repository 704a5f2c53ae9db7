# @package train
# The paper's learning rate (0.01) with the authors' code's min-max flag on (per finger, fitted on
# each fold's training part). Used by +experiment=paper_protocol_authors.
lr: 0.01
scaling: minmax
