"""The ``jaxgear`` command: ``simulate``, ``params``, ``dofs``, ``diagnose``, ``dataset``
and ``fit`` (from `identification`, an entry point loaded when the parser is built).

`add_rig_options`, `build_rig`, `Parser` and `say` are public so that a subcommand
defined in another package takes the same rig options with the same meaning.
"""

from ._main import main as main
from ._options import Parser as Parser
from ._options import add_rig_options as add_rig_options
from ._options import build_rig as build_rig
from ._options import say as say
