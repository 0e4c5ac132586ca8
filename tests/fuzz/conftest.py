import pytest


@pytest.fixture(autouse=True)
def _the_fuzz_tried_its_cases(request):
    """After a test marked by :func:`tests.fuzz.fuzz_cases` (or ``fuzz_cases(counts, key,
    minimum)`` itself): each of its counters rose by at least its minimum (printed; run with
    ``-s`` to see the counts)."""
    checks = [marker.args for marker in request.node.iter_markers("fuzz_cases")]
    before = [counts[key] for counts, key, _ in checks]
    yield
    for (counts, key, minimum), start in zip(checks, before):
        tried = counts[key] - start
        print(f"\nfuzz: {request.node.name}: {tried} {key}")
        assert tried >= minimum, f"{request.node.name}: {tried} {key}, fewer than {minimum}"
