"""Client of thermoloco's Evaluator gRPC service (package thermoloco.v1).

The messages and stubs in ``thermoloco_pb2`` and ``thermoloco_pb2_grpc`` are generated from
``proto/thermoloco.proto`` by ``generate.sh``; this module adds a small wrapper that sends the
bearer token, streams an evaluation's progress and returns its result.
"""

from __future__ import annotations

import json
from typing import Callable, Iterable, Optional

import grpc

from thermoloco_client import thermoloco_pb2 as pb
from thermoloco_client import thermoloco_pb2_grpc as pb_grpc

__all__ = ["Client", "connect", "pb"]

# Largest message accepted (a result with its CSV files), bytes.
MAX_MESSAGE_BYTES = 256 * 1024 * 1024


class Client:
    """An Evaluator client over one channel; every call carries ``authorization: Bearer TOKEN``."""

    def __init__(self, channel: grpc.Channel, token: str):
        self._stub = pb_grpc.EvaluatorStub(channel)
        self._metadata = (("authorization", f"Bearer {token}"),)

    def list_policies(self) -> list:
        """The policies the evaluator can evaluate (``PolicyInfo`` messages)."""
        return list(self._stub.ListPolicies(pb.ListPoliciesRequest(), metadata=self._metadata).policies)

    def evaluate(
        self,
        scenario: str,
        policies: Iterable[str],
        seed: int = 0,
        on_progress: Optional[Callable[[pb.EvaluateProgress], None]] = None,
        **parameters,
    ) -> pb.EvaluationResult:
        """Runs ``scenario`` on ``policies`` and returns the result; ``parameters`` are the fields of
        ``EvaluationParameters`` (``trials=2``, ``terrains=["slope_course"]``, ...). A refused request
        raises ``grpc.RpcError`` with the status (NOT_FOUND, INVALID_ARGUMENT, ...)."""
        request = pb.EvaluateRequest(
            scenario=scenario,
            policies=list(policies),
            seed=seed,
            parameters=pb.EvaluationParameters(**parameters),
        )
        for progress in self._stub.Evaluate(request, metadata=self._metadata):
            if on_progress is not None:
                on_progress(progress)
            if progress.HasField("result"):
                return progress.result
        raise RuntimeError("the evaluation stream ended without a result")

    def get_result(self, evaluation_id: int) -> pb.EvaluationResult:
        """A finished evaluation's result, by id."""
        return self._stub.GetResult(pb.GetResultRequest(id=evaluation_id), metadata=self._metadata)

    def cancel(self, evaluation_id: int) -> bool:
        """Cancels a running evaluation."""
        return self._stub.Cancel(pb.CancelRequest(id=evaluation_id), metadata=self._metadata).cancelled


def connect(url: str, token: str, ca_pem: Optional[bytes] = None) -> Client:
    """A client of the evaluator at ``url`` (``host:port``, or ``http://``/``https://host:port``);
    TLS when ``ca_pem`` (the PEM certificate to trust) is given."""
    target = url.split("://", 1)[-1]
    options = [
        ("grpc.max_receive_message_length", MAX_MESSAGE_BYTES),
        ("grpc.max_send_message_length", MAX_MESSAGE_BYTES),
    ]
    if ca_pem is not None:
        channel = grpc.secure_channel(target, grpc.ssl_channel_credentials(root_certificates=ca_pem), options)
    else:
        channel = grpc.insecure_channel(target, options)
    return Client(channel, token)


def reports(result: pb.EvaluationResult) -> dict:
    """Every policy's report of a result, by policy name (from ``result_json``)."""
    return json.loads(result.result_json)["reports"]
