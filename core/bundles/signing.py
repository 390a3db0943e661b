"""Ed25519 signatures for bundle manifests and the short-lived "latest" document (docs/bundle-format.md).

A signature document names its key by id (the first 16 hex digits of the sha256 of the raw public key),
so a vehicle that trusts several keys (during a rotation) knows which one to check. A key rotation is
a record that the old key signs: the new public key and its id. A vehicle that trusts the old key
accepts the new one from the record alone, and no unsigned key is ever trusted.
"""

from __future__ import annotations

import base64
import hashlib
from dataclasses import dataclass

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from core.errors import BundleError

ALGORITHM = "ed25519"


class VerificationError(BundleError):
    """A bundle, manifest or latest document failed verification; `reason` says which check."""

    kind = "verification_failed"

    def __init__(self, message: str, reason: str, **where: object) -> None:
        self.reason = reason
        super().__init__(message, reason=reason, **where)


def key_id_of(public: Ed25519PublicKey) -> str:
    raw = public.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return hashlib.sha256(raw).hexdigest()[:16]


@dataclass(frozen=True, slots=True)
class TrustedKey:
    key_id: str
    public: Ed25519PublicKey

    @classmethod
    def from_pem(cls, pem: bytes | str) -> TrustedKey:
        data = pem.encode() if isinstance(pem, str) else pem
        try:
            public = serialization.load_pem_public_key(data)
        except ValueError as e:
            raise VerificationError(f"not a PEM public key: {e}", reason="key") from e
        if not isinstance(public, Ed25519PublicKey):
            raise VerificationError("the public key is not an Ed25519 key", reason="key")
        return cls(key_id_of(public), public)

    def pem(self) -> str:
        return self.public.public_bytes(serialization.Encoding.PEM,
                                        serialization.PublicFormat.SubjectPublicKeyInfo).decode()


class SigningKey:
    def __init__(self, private: Ed25519PrivateKey) -> None:
        self.private = private
        self.trusted = TrustedKey(key_id_of(private.public_key()), private.public_key())

    @property
    def key_id(self) -> str:
        return self.trusted.key_id

    @classmethod
    def generate(cls) -> SigningKey:
        return cls(Ed25519PrivateKey.generate())

    @classmethod
    def from_pem(cls, pem: bytes) -> SigningKey:
        private = serialization.load_pem_private_key(pem, password=None)
        if not isinstance(private, Ed25519PrivateKey):
            raise BundleError("the signing key is not an Ed25519 private key")
        return cls(private)

    def private_pem(self) -> bytes:
        return self.private.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                          serialization.NoEncryption())

    def sign(self, data: bytes) -> dict[str, str]:
        return {"algorithm": ALGORITHM, "key_id": self.key_id,
                "signature": base64.b64encode(self.private.sign(data)).decode()}

    def rotate_to(self, new: SigningKey) -> dict[str, str]:
        """The record, signed by this (old) key, that introduces `new` to vehicles that trust this one."""
        body = _rotation_body(new.key_id, new.trusted.pem())
        return {"new_key_id": new.key_id, "new_public_key_pem": new.trusted.pem(), "signed_by": self.sign(body)}


def verify(data: bytes, signature: dict | None, trusted: list[TrustedKey], what: str) -> TrustedKey:
    """The trusted key whose signature `signature` is over `data`; VerificationError otherwise."""
    if not signature:
        raise VerificationError(f"the {what} is not signed", reason="unsigned")
    if not isinstance(signature, dict) or not isinstance(signature.get("signature"), str):
        raise VerificationError(f"the {what}'s signature is malformed", reason="signature")
    if signature.get("algorithm") != ALGORITHM:
        raise VerificationError(f"the {what} is signed with {signature.get('algorithm')!r}, not {ALGORITHM}",
                                reason="signature")
    key = next((k for k in trusted if k.key_id == signature.get("key_id")), None)
    if key is None:
        raise VerificationError(f"the {what} is signed by key {signature.get('key_id')!r}, which is not trusted",
                                reason="untrusted_key", trusted=",".join(k.key_id for k in trusted))
    try:
        key.public.verify(base64.b64decode(signature.get("signature", ""), validate=True), data)
    except (InvalidSignature, ValueError) as e:
        raise VerificationError(f"the {what}'s signature does not match its content", reason="signature") from e
    return key


def accept_rotation(record: dict, trusted: list[TrustedKey]) -> TrustedKey:
    """The new key a rotation record introduces, if a trusted key signed it."""
    if not isinstance(record, dict):
        raise VerificationError("a key rotation record is not an object", reason="signature")
    body = _rotation_body(str(record.get("new_key_id", "")), str(record.get("new_public_key_pem", "")))
    verify(body, record.get("signed_by"), trusted, "key rotation record")
    new = TrustedKey.from_pem(record["new_public_key_pem"])
    if new.key_id != record["new_key_id"]:
        raise VerificationError("the rotation record's key id does not match its key", reason="key")
    return new


def _rotation_body(key_id: str, pem: str) -> bytes:
    return f"fleetcast key rotation\n{key_id}\n{pem}".encode()
