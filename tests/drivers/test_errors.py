"""Which driver errors are a link's (the daemon recovers the link: reconnect, re-home)
and which are the controller's say about one command."""

from headd.drivers.errors import (
    FaultError,
    HeadTimeoutError,
    ImplausibleStateError,
    LimitError,
    NotAvailableError,
    NotConfiguredError,
    ProtocolError,
    RefusedQueryError,
    StaleReplyError,
    is_link_error,
)


def test_what_counts_as_a_link_error():
    assert is_link_error(NotAvailableError("serial link lost"))
    assert is_link_error(HeadTimeoutError("no complete reply"))
    assert is_link_error(ProtocolError("non-ASCII bytes in reply"))          # garbled
    assert not is_link_error(ProtocolError("refused", code=13))             # the controller's say
    for err in (LimitError("x"), FaultError("x"), NotConfiguredError("not homed"),
                FaultError("refused '#1HM'", code=11), NotConfiguredError("x", code=13)):
        assert not is_link_error(err)
    # What the controller says cannot be trusted: it refuses a pure query, a reply belongs
    # to another request, a state cannot be true.
    assert is_link_error(RefusedQueryError("refused the query", refusal="ERR013 x", code=13))
    assert is_link_error(StaleReplyError("12 answers, expected 0"))
    assert is_link_error(ImplausibleStateError("pan reads 4999.995 deg"))
