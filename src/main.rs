fn main() -> std::process::ExitCode {
    aquabot::cli::main()
}
