"""Report: results read back from MLflow, rendered as tables, figures and prose in reports/."""
