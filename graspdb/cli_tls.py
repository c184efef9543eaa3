"""TLS and access-control options shared by the zenoh commands (serve, query, track, pose
publish): certificate files in, runtime.session.Tls / Access out."""

from __future__ import annotations


def add_tls_args(p, serving: bool = False) -> None:
    """--tls-ca/--tls-cert/--tls-key (and for the service --tls-server-only, --allow-query,
    --allow-publish) on parser ``p``."""
    p.add_argument("--tls-ca", metavar="PEM",
                   help="CA certificate that authenticates the other side of tls/ endpoints")
    p.add_argument("--tls-cert", metavar="PEM", help="this side's TLS certificate "
                   + ("(the listener's)" if serving else "(a client certificate, for mutual "
                                                        "TLS)"))
    p.add_argument("--tls-key", metavar="PEM", help="the private key of --tls-cert")
    if serving:
        p.add_argument("--tls-server-only", action="store_true",
                       help="do not require client certificates (default with --tls-ca: "
                            "mutual TLS, only clients whose certificate the CA signed)")
        p.add_argument("--allow-query", action="append", default=[], metavar="CN",
                       help="with mutual TLS: client certificate common name allowed to "
                            "query grasps (repeatable); with any --allow-*, all else is denied")
        p.add_argument("--allow-publish", action="append", default=[], metavar="CN",
                       help="with mutual TLS: common name allowed to publish object poses "
                            "(repeatable)")


def tls_from_args(args):
    """(runtime.session.Tls or None, runtime.session.Access or None) from parsed options;
    InvalidValueError for certificate files that do not exist or half a key pair."""
    from graspdb.errors import InvalidValueError
    from graspdb.runtime.session import Access, Tls

    ca = getattr(args, "tls_ca", None)
    allow_q, allow_p = getattr(args, "allow_query", []), getattr(args, "allow_publish", [])
    if ca is None:
        if args.tls_cert or args.tls_key or allow_q or allow_p:
            raise InvalidValueError("--tls-ca", None, "a CA certificate (PEM) with "
                                    "--tls-cert, --tls-key, --allow-query or --allow-publish")
        return None, None
    tls = Tls(ca, args.tls_cert, args.tls_key,
              mutual=not getattr(args, "tls_server_only", False))
    access = Access(tuple(allow_q), tuple(allow_p)) if (allow_q or allow_p) else None
    return tls, access
