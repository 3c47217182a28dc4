"""Training curves read back from MLflow for the report: learning curves only."""

from __future__ import annotations

from mlflow.tracking import MlflowClient

from wganvo.evaluation.history import run_curves


def test_only_learning_curves_reach_the_report(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = MlflowClient(uri)
    run = client.create_run(client.create_experiment("x"))
    rid = run.info.run_id
    for step in (1, 2, 3):
        client.log_metric(rid, "pose_loss", 1.0 / step, step=step)
        client.log_metric(rid, "system/cpu_utilization_percentage", 50.0 + step, step=step)
        client.log_metric(rid, "train_seconds", 0.1 * step, step=step)
        client.log_metric(rid, "unaligned.t_rel", 9.0, step=step)
    client.log_metric(rid, "t_rel", 9.0, step=0)  # an evaluation's one value
    curves = run_curves(uri, rid)
    assert list(curves) == ["pose_loss"]
    steps, values = curves["pose_loss"]
    assert steps.tolist() == [1, 2, 3] and values.tolist() == [1.0, 0.5, 1.0 / 3]
