#pragma once
// Private helpers shared by the LLM client sources (not part of the server library's API).
#include <chrono>
#include <optional>
#include <string>

#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/llm/llm.hpp"

namespace llmaterial::llm::detail {

std::string seconds_text(double s);
/// base + path with one '/' between them.
std::string join_url(const std::string& base, const std::string& path);
/// base (with or without a trailing /v1) + "/v1" + path.
std::string openai_url(const std::string& base, const std::string& path);
/// Transport failure → llm_error; a first-byte timeout on an LLM stream reads as "no first token".
llm_error from_http(const http_error& e, const llm_endpoint& ep, bool streaming_llm);
/// Non-2xx status → llm_error naming the URL, the status, the server's message and a hint.
llm_error from_status(const http_response& r, const std::string& url, const llm_endpoint& ep);
/// The endpoint's timeouts, the total one capped by the attempt's deadline.
http_timeouts timeouts_of(const llm_endpoint& e, std::optional<std::chrono::steady_clock::time_point> deadline);

}  // namespace llmaterial::llm::detail
