"""The ``clearway`` command line. One module per subcommand; ``main`` wires them."""
