"""Printing measured figures from tests to the terminal, outside pytest's capture."""


def print_table(request, title, rows):
    """Write ``rows`` to the terminal, outside pytest's output capture."""
    tr = request.config.pluginmanager.get_plugin("terminalreporter")
    cap = request.config.pluginmanager.get_plugin("capturemanager")
    if tr is None or cap is None or not rows:
        return
    with cap.global_and_fixture_disabled():
        tr.write_line("")
        tr.write_line(title)
        for row in rows:
            tr.write_line("  " + row)
