from .cli import main

if __name__ == "__main__":  # guard: batch's spawn/forkserver workers re-import the main module
    main()
