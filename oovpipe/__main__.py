from oovpipe.cli import app

app(prog_name="oovpipe")
