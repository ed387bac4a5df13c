"""monitorgp: learning an agent's monitoring strategy by genetic programming.

A re-creation of Atkin & Cohen (1993). The package is layered; data flows one way:
``language`` (programs) → ``sim`` (the world and the compiled evaluator) → ``evolve`` →
``experiment`` → ``studies`` (questions over stored results; ``reading`` says what a program does)
→ ``report``; ``cli`` knows them all.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
