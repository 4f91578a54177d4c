"""The commands of ``oovpipe``, one module per group; ``oovpipe.cli`` registers them."""
