"""The S3 client for AOT, anonymous (UNSIGNED) by default as the public bucket wants, and what its errors mean.

Credentials are used only when the user gives them (a profile, or credentials in the environment); an explicit
endpoint URL wins, and otherwise botocore itself honours ``AWS_ENDPOINT_URL`` / ``AWS_ENDPOINT_URL_S3``. Retries
are set explicitly (botocore "standard" mode) so a flaky link is survivable.
"""

from __future__ import annotations

import os

import boto3
from botocore import UNSIGNED
from botocore.config import Config
from botocore.exceptions import ClientError

from pipeline.core.errors import AOTFormatError

DEFAULT_REGION = "us-east-1"  # the AOT bucket's region; any region works for an explicit endpoint
DEFAULT_WORKERS = 16   # parallel listings and transfers, and the connection pool sized for them
DEFAULT_ATTEMPTS = 10  # tries per request (botocore) and per object (the transfer)


class DownloadError(RuntimeError):
    """Objects that could not be listed or fetched after every attempt (the link, not the input, is at fault)."""


def client_error(exc: ClientError, bucket: str, key: str) -> AOTFormatError:
    """A refusal by S3 (no such bucket, access denied, ...) as the input error it is, naming the object."""
    code = exc.response.get("Error", {}).get("Code", "")
    where = f"s3://{bucket}/{key}"
    if code == "NoSuchBucket":
        return AOTFormatError(f"bucket {bucket!r} does not exist", file=where)
    if code in ("AccessDenied", "403", "AllAccessDisabled"):
        return AOTFormatError(
            f"access denied to bucket {bucket!r} (anonymous access needs a public bucket; try --profile)", file=where
        )
    return AOTFormatError(f"S3 error {code or exc}", file=where)


def client_config(*, attempts: int = DEFAULT_ATTEMPTS, workers: int = DEFAULT_WORKERS, sign: bool = False,
                  path_style: bool = False) -> Config:
    """botocore settings: standard retries with ``attempts`` tries in all, a connection pool per worker."""
    if attempts < 1:
        raise ValueError(f"attempts must be >= 1, got {attempts}")
    kwargs = {
        "retries": {"mode": "standard", "total_max_attempts": attempts},  # tries in all, first included
        "max_pool_connections": max(10, workers + 4),
        "connect_timeout": 10,
        "read_timeout": 60,
    }
    if not sign:
        kwargs["signature_version"] = UNSIGNED
    if path_style:  # local endpoints (moto, MinIO) are addressed by path, not by bucket host name
        kwargs["s3"] = {"addressing_style": "path"}
    return Config(**kwargs)


def make_client(
    *,
    endpoint_url: str | None = None,
    profile: str | None = None,
    sign: bool | None = None,
    attempts: int = DEFAULT_ATTEMPTS,
    workers: int = DEFAULT_WORKERS,
    region: str | None = None,
):
    """An S3 client. ``sign=None`` means: sign when credentials are given (a profile, or ``AWS_PROFILE`` /
    ``AWS_ACCESS_KEY_ID`` in the environment), else anonymous; ``sign=False`` is always anonymous.

    ``endpoint_url=None`` leaves botocore to read ``AWS_ENDPOINT_URL`` (or ``AWS_ENDPOINT_URL_S3``).
    """
    if sign is None:
        sign = bool(profile or os.environ.get("AWS_PROFILE") or os.environ.get("AWS_ACCESS_KEY_ID"))
    session = boto3.session.Session(profile_name=profile) if profile else boto3.session.Session()
    custom_endpoint = endpoint_url or os.environ.get("AWS_ENDPOINT_URL_S3") or os.environ.get("AWS_ENDPOINT_URL")
    config = client_config(attempts=attempts, workers=workers, sign=sign, path_style=bool(custom_endpoint))
    return session.client(
        "s3",
        endpoint_url=endpoint_url,
        region_name=region or session.region_name or DEFAULT_REGION,
        config=config,
    )
